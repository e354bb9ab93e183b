"""irs-casadi: IRS-assisted UAV-NOMA resource allocation and 3D trajectory design.

The package layout follows the paper's section headings:

- ``scenario``                  Tables I and II (system parameters)
- ``geometry``, ``channel``     Sec. II-A/B (distances, angles, Rician channels)
- ``noma``                      Sec. II-C (NOMA rates and decoding thresholds)
- ``flight``                    Sec. II-D (rotary-wing flight power)
- ``phase``                     Sec. IV-A, Theorem 1 (IRS phase policy)
- ``outage``                    Sec. IV-A (outage-guaranteed effective gains)
- ``surrogate``                 Sec. IV-A (ReLU network approximation)
- ``scheduling``                Sec. IV-B, Algorithm 1 (subproblem 1)
- ``trajectory``                Sec. IV-C, Algorithm 2 (subproblem 2)
- ``alternating``               Sec. IV-D, Algorithm 3
- ``schemes``                   Sec. V (proposed scheme and baselines)
- ``evaluation``                certificate and Monte-Carlo outage evaluator
"""

__version__ = "0.1.0"
