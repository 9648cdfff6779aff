"""The paper's published numbers, labelled as such (never computed here).

:data:`PAPER_ALTITUDE`: Q variant -> (rise time [s], settling time [s], settling min, settling max,
overshoot [%], RMSE [m]) of the altitude runs; :data:`PAPER_TRACKING`: (trajectory, controller) ->
(x RMSE, y RMSE) [m] of the tracking runs.
"""

from __future__ import annotations

PAPER_ALTITUDE = {
    1: (2.0138, 3.8157, 1.4725, 1.6258, 0.1095, 0.6339),
    2: (1.0619, 9.7043, 0.7311, 0.8206, 1.3647, 1.2574),
    3: (2.1381, 3.8557, 1.7024, 1.8816, 0.0227, 0.5016),
    4: (2.1696, 3.8689, 1.7855, 1.9782, 0.0, 0.4722),
    5: (2.1717, 3.8699, 1.7919, 1.9857, 0.0, 0.4705),
}


PAPER_TRACKING = {
    ("circle", "lqr"): (1.0204, 0.7453),
    ("circle", "lqg"): (0.8630, 0.7426),
    ("figure8", "lqr"): (1.1891, 0.9146),
    ("figure8", "lqg"): (0.7395, 0.9037),
}

PAPER_PAYLOAD_KG = 0.2
"""The paper's payload (Table "Payload specifications": a solid 8 cm cube), flown by the demo."""
