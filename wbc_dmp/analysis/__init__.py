"""Analysis of the DMP stability argument (paper III-C, (19)-(22)) and of the tracking loop.

* :mod:`wbc_dmp.analysis.stability` (a package, one concept per module): the paper's Lyapunov matrix,
  trajectory checkers (phase, tau, contraction, Lyapunov decay), the moving-goal system (21) and its goal
  speed limit, and contraction measured on real executions (displaced copies stepped side by side, against
  (20) and the certificate; the polynomial phase under both tau models).
* :mod:`wbc_dmp.analysis.loop`: per-axis Cartesian PID + feedforward loop after inverse dynamics
  (python-control), continuous and sampled with a one-period delay.
* :mod:`wbc_dmp.analysis.loop_limits`: the closed loop against the linear loop model while QP limits
  are active (effective gain, bandwidth, recovery), and the paper's 60 Hz outer loop on a position servo.
* :mod:`wbc_dmp.analysis.figures`: Bode/Nyquist, pole map and V plots (Agg canvas).
"""

from .figures import plot_bode_nyquist, plot_pole_map, plot_V  # noqa: F401
from .loop import (  # noqa: F401
    DEFAULT_GAINS,
    DEFAULT_RATES_HZ,
    PIDGains,
    analyse_loop,
    analyse_rates,
    bandwidth,
)
from .loop_limits import compare_under_limits, design_servo_gain, servo_loop  # noqa: F401
from .responses import compare_step, reference_bandwidth, step_metrics  # noqa: F401
from .stability import (  # noqa: F401
    READINGS,
    check_contraction,
    check_lyapunov,
    check_lyapunov_decay,
    check_phase,
    check_tau,
    check_trajectory,
    goal_speed_limit,
    measure_contraction,
    measure_phase_contraction,
    moving_goal_error_model,
    paper_P,
    perturb_execution,
    rollout_linear_dmp,
    run_ensemble,
    steady_state_tracking_error,
    system_matrix,
)
