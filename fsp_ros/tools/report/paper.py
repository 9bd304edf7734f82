"""The numbers the paper quotes (its tables and figures are not in the text), SI units."""

from __future__ import annotations

#: Rated load of platform and payload, N (50 kg at g = 9.8 m/s²).
LOAD = 490.0
#: Compensation range at the Table 3 pose, m.
COMPENSATION_RANGE = (27.9e-9, 47.4e-9)
#: FEM check of leg 1: Ansys result and the paper's theory, m, and their relative difference.
FEM_ANSYS = 42.333e-9
FEM_THEORY = 40.831e-9
FEM_DIFFERENCE = 0.0368
#: Disturbance cases (Figs 15-17): voltage V, axial force N, compensation m.
#: Nominal: means; step (200 N at 1 s): value after the step; sine (150 N, 1 Hz): peak.
DISTURBANCE = {
    "nominal": {"voltage": 77.1, "force": 81.2, "compensation": 38.5e-9},
    "step": {"voltage": 108.5, "force": 122.8, "compensation": 54.3e-9},
    "sine": {"voltage": 100.7, "force": 113.9, "compensation": 50.3e-9},
}
#: Nominal mean voltage as a share of V_max.
NOMINAL_VOLTAGE_SHARE = 0.514
#: Step disturbance: force N, onset s. Sine disturbance: amplitude N, frequency Hz.
STEP_FORCE, STEP_TIME = 200.0, 1.0
SINE_AMPLITUDE, SINE_FREQUENCY = 150.0, 1.0
#: Saturation limits: V_max V and F_max N.
MAX_VOLTAGE = 150.0
MAX_FORCE = 169.65
#: Platform height of the manipulability map (Fig 12), m.
MANIPULABILITY_HEIGHT = 0.270
#: Hidden-layer grid search (Fig 5): candidates, best size, its validation MSE (normalised units).
HIDDEN_SIZES = (10, 20, 30, 40, 50)
BEST_HIDDEN = 30
BEST_VALIDATION_MSE = 0.001307
#: Sample-size ablation (Fig 6): candidates and the best.
SAMPLE_SIZES = (200, 500, 1000, 1500, 2000)
BEST_SAMPLE_SIZE = 2000
#: LM network forward kinematics: largest and smallest relative error (fractions), absolute m.
LM_MAX_RELATIVE_ERROR = 0.005
LM_MIN_RELATIVE_ERROR = 8.09e-6
LM_ABSOLUTE_ERROR = 0.02e-3
#: Training-MSE goals: 1e-6 in the MATLAB paragraph and for Table 5, 1e-4 in step (3) of the procedure.
TRAINING_GOAL = 1e-6
TRAINING_GOAL_ALTERNATIVE = 1e-4
#: Hidden neurons: 30 in step (3) and the grid search, 10 in the MATLAB paragraph of the same section.
HIDDEN_IN_MATLAB_TEXT = 10
