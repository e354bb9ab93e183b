"""The outage-guaranteed gain surrogate (Sec. IV-A): the ReLU network, the roles a
network serves, its training inputs and labels, its accuracy, the artefact on disk
(weights, scaling, input box, sidecar) and training (``training``, the only module
that imports torch; its names are imported on first use).
"""

from __future__ import annotations

from irs_casadi.common import lazy_surface

_NAMES = {
    "DTYPES": "training",
    "FORMAT_VERSION": "artefact",
    "FitResult": "training",
    "MODELS_ENV": "folders",
    "NETWORK_ROLES": "roles",
    "NMSE_TARGET": "metrics",
    "REFERENCE_FACTOR": "quality",
    "ReluNetwork": "network",
    "SamplingSettings": "sampling",
    "Surrogate": "artefact",
    "TrainSettings": "training",
    "UNIFORM": "sampling",
    "USER_MODELS_ENV": "folders",
    "accuracy": "metrics",
    "check": "training",
    "default_models_dir": "folders",
    "evaluate": "metrics",
    "fit": "training",
    "generate_dataset": "sampling",
    "input_box": "sampling",
    "input_scaling": "training",
    "inv_gain_labels": "sampling",
    "load": "artefact",
    "load_for_scenario": "artefact",
    "model_dir_for": "folders",
    "models_search_path": "folders",
    "output_path": "folders",
    "probe_points": "artefact",
    "random_network": "network",
    "roles_to_train": "roles",
    "sample_inputs": "sampling",
    "save": "artefact",
    "scenario_from_label_params": "training",
    "serves": "roles",
    "shipped_errors": "quality",
    "shipped_models_dir": "folders",
    "sidecar_errors": "quality",
    "stack_inputs": "network",
    "train_role": "training",
    "unfit_reason": "artefact",
    "user_models_dir": "folders",
}
_MODULES = ("artefact", "folders", "quality", "training")

__getattr__, __dir__, __all__ = lazy_surface(__name__, _NAMES, _MODULES)
