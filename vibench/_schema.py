"""The one documented column schema of the results table.

Every row the runner produces has exactly these core columns (in this order),
followed by case-specific columns (prefixed ``case_``) that a case adds for its
own references.  A metric that does not apply to a cell is ``None`` (NaN in the
DataFrame), never 0.
"""

from __future__ import annotations

COLUMNS: dict[str, str] = {
    "cell_id": "hash of the cell's full configuration (resume key)",
    "code_version": "hash of the sources that made the row (engine, scheme, case, model, "
                    "reference); a resumed bench recomputes a row whose code changed",
    "study": "which study of the bench the cell belongs to (a registered study, or 'run')",
    "task": "run (a time integration) | stability (the linear theory of the case)",
    "case": "case name (registry key)",
    "scheme": "scheme name (registry key)",
    "family": "declared family of the scheme (variational, runge-kutta, peer, ...)",
    "nodes": "number of spatial nodes",
    "dt": "time step (initial step for adaptive runs)",
    "steps": "number of time steps requested",
    "t_final": "final time = dt * steps",
    "rtol": "relative tolerance of an adaptive run (None: fixed step)",
    "atol": "absolute tolerance of an adaptive run (None: fixed step)",
    "params": "case parameters as a JSON object (defaults merged with --set)",
    "status": "ok | unstable (the state not finite or past 1e6 x its initial size, or the "
              "energy change, or an open system's energy balance, past 1e3 x E_s) | failed",
    "reason": "why a run is not ok (None when ok)",
    "failed_step": "step by which the run was unstable or failed (None when ok)",
    "wall_time_s": "run time without compilation (minimum over repeats)",
    "compile_time_s": "tracing + compilation time of the first call",
    "repeats": "number of timed runs behind wall_time_s",
    "energy_error": "max_t |E(t) - E(0)| / E_s (closed systems), max_t over every step (taken "
                    "inside the compiled loop; over saved frames for a scheme that does "
                    "not report per-step extremes), as every max_t column; E_s, the "
                    "energy scale: "
                    "|E(0)| for a rod, and for a case with flow, circulation or gravity "
                    "the kinetic plus elastic energy of its initial perturbation with "
                    "those switched off (AbstractCase.energy_scale), positive definite",
    "energy_drift": "least-squares slope of the relative energy error, times the horizon "
                    "(over the saved frames, evenly spaced in time)",
    "energy_oscillation": "spread of the relative energy error left after removing the drift",
    "energy_balance_error": "max_t |E(t) - E(0) - int P dt| / E_s (open systems)",
    "momentum_error": "max_t |P(t) - P(0)| / scale, linear momentum (free systems)",
    "angular_momentum_error": "max_t |J(t) - J(0)| / scale, angular momentum (free systems)",
    "fluid_momentum_error": "max_t |P_f(t) - P_f(0)| / scale, the fluid's momentum sum p_psi "
                            "(closed loops of fluid)",
    "volume_error": "max_t max |g(q)|, the volume / constraint residual (fluid models with a "
                    "volume constraint)",
    "rotation_drift": "max_t max_i | |quaternion_i| - 1 | (models with rotations)",
    "error_vs_reference": "max-norm error of the final configuration against a reference run",
    "position_error": "the same over the positions and fluid labels only",
    "rotation_error": "the same over the rotations only (angles; quaternion components)",
    "newton_iterations": "mean Newton iterations per step (implicit schemes)",
    "jacobian_updates": "mean Jacobian evaluations + factorizations per step (implicit schemes)",
    "num_steps": "steps actually taken (adaptive runs may differ from 'steps')",
    "rhs_evals": "right-hand-side (or residual) evaluations, where the scheme counts them",
    "temporal_order": "declared temporal order of the scheme",
    "symplectic": "declared: is the scheme symplectic",
    "provenance": "JSON: git commit and dirty flag, versions of vibench and the numerical "
                  "libraries, JAX backend, device, x64 and the XLA compiler options (results.jsonl "
                  "only, not results.csv)",
}

HISTORY_COLUMNS: dict[str, str] = {
    "t": "time",
    "energy_error": "(E(t) - E(0)) / E_s, signed (E_s: see the energy_error column)",
    "energy_balance_error": "(E(t) - E(0) - int P dt) / E_s, signed",
    "momentum_error": "|P(t) - P(0)| / scale",
    "angular_momentum_error": "|J(t) - J(0)| / scale",
    "fluid_momentum_error": "|P_f(t) - P_f(0)| / scale",
    "volume_error": "volume / constraint residual",
    "rotation_drift": "max_i | |quaternion_i| - 1 |",
}
