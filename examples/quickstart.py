# %% [markdown]
# # irs-casadi quick start
#
# From a scenario to a certified design, two schemes compared, a small sweep and a
# figure. This is a percent-format script: run it with `python examples/quickstart.py`,
# or open it as a notebook (VS Code, or Jupyter with jupytext). `tests/test_examples.py`
# runs it, so it cannot rot. It keeps N small (60 slots instead of the paper's 500) so
# that it runs in well under a minute; the numbers therefore differ slightly from the
# paper's default run.

# %%
import os
import tempfile
from pathlib import Path

import irs_casadi as ic
from irs_casadi.figures import plotting
from irs_casadi.workflows import sweeps

OUT = Path(os.environ.get("IRS_CASADI_EXAMPLE_OUT", "out/quickstart"))
OUT.mkdir(parents=True, exist_ok=True)

# %% [markdown]
# ## 1. A scenario
# `Scenario()` is the paper's Table II (K = 3 users, T = 50 s, R_min = 3 bit/s/Hz);
# any parameter can be changed by keyword, in SI units (names carry the unit).

# %%
scen = ic.Scenario(N=60)
print(f"K = {scen.K} users, N = {scen.N} slots of {scen.tau_s:.3f} s, "
      f"peak power {scen.p_peak_w:.2f} W, noise {scen.noise_w:.3g} W")

# %% [markdown]
# ## 2. One call to a certified result
# `optimize` runs the paper's Algorithm 3 for a scheme ("ps", the proposed scheme, by
# default) and checks the design independently of the optimizer: constraints C1-C15,
# the objective recomputed from the positions, and a Monte-Carlo of the outage. It
# raises if the run is not solved and certified.

# %%
ps = ic.optimize(scen, realizations=300)
print(ps.summary())
assert ps.certificate["ok"]

# %% [markdown]
# In a notebook, `ps` alone displays an HTML summary; `ps.plot()` draws the trajectory,
# `ps.save(folder)` writes `result.json` (reloaded by `ic.load_result`), and
# `ps.to_mat(path)` a MATLAB file.

# %%
ps.plot(OUT / "trajectory_ps.pdf")
ps.save(OUT / "ps")
print(repr(ic.load_result(OUT / "ps")))

# %% [markdown]
# ## 3. Two schemes compared
# The OMA baseline serves one user per slot. Both results are certified.

# %%
oma = ic.optimize(scen, "oma", realizations=300)
for r in (ps, oma):
    o = r.objective
    print(f"{r.scheme:>4}: total {o['total_w']:.4f} W = comm {o['comm_w']:.4g} W "
          f"+ fly {o['fly_w']:.4f} W")
print(f"NOMA saves {1e3 * (oma.objective['comm_w'] - ps.objective['comm_w']):.3f} mW "
      "of communication power")
fig = plotting.trajectory_figure([ps, oma])
plotting.save_figure(fig, OUT / "ps_vs_oma.png")

# %% [markdown]
# ## 4. A small sweep
# `irs_casadi.workflows.sweeps` runs a list of (scenario, scheme, options) specs, caches every
# finished run by a hash of its inputs (an interrupted sweep resumes) and certifies
# each one. Here: PS against the minimum rate R_min.

# %%
cache = Path(tempfile.mkdtemp(prefix="irs-quickstart-cache-"))
specs = [sweeps.RunSpec(scenario={"N": 60, "rmin_bps_hz": r}, scheme="ps",
                         options={"realizations": 300}, tags={"rmin": r})
          for r in (1.0, 2.0, 3.0)]
records = sweeps.run_sweep(specs, cache, executor="serial", progress=False)
rows = []
for rec in records:
    print(f"R_min = {rec.tags['rmin']:.1f}: {rec.status}, certified {rec.certified}, "
          f"total {rec.objective['total_w']:.4f} W, comm {rec.objective['comm_w']:.4g} W")
    rows.append({"x": rec.tags["rmin"], "comm_w": rec.objective["comm_w"], "scheme": "PS"})

# %% [markdown]
# ## 5. A figure in the paper's format
# `plotting.paper_style()` applies the project's IEEE style (one column is 3.5 in);
# `save_figure` writes a PNG and a vector PDF.

# %%
with plotting.paper_style():
    fig, ax = plotting.figure("single")
    plotting.plot_power_vs_x(rows, ax, y_key="comm_w", x_label="R_min (bit/s/Hz)",
                             y_label="communication power (W)")
    ax.set_yscale("log")
    paths = plotting.save_figure(fig, OUT / "comm_power_vs_rmin.png")
print("wrote", ", ".join(str(p) for p in paths))
