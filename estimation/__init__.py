"""State estimation for cooperative landing (thesis 6.2.2, 3.5.2).

* CooperativeEKF: error-state EKF holding drone and boat (ENU position, velocity, attitude
  quaternion, IMU biases), partial stacked Joseph updates, late-measurement replay, the
  other-vehicle reliability flag and the relative state for the MPC.
* estimate_heave / HeaveEstimator: FFT + least-squares heave identification and prediction.

Imports nothing from gnss/ or control/: inputs are the dataclasses of estimation.measurements.
"""

from estimation.consistency import error_state, nees, nees_bounds
from estimation.ekf import CooperativeEKF, EkfConfig, VehicleInit
from estimation.heave import HeaveComponent, HeaveEstimate, HeaveEstimator, estimate_heave, vertical_acceleration
from estimation.measurements import (GnssFix, HeadingFix, HeightFix, ImuSample, RelativeBaseline, SharedState,
                                     VEHICLES)
from estimation.outputs import FilterOutput, RelativeState, VehicleEstimate
from estimation.vehicle_model import GRAVITY_ENU, ProcessNoise

__all__ = [
    "CooperativeEKF", "EkfConfig", "VehicleInit", "ProcessNoise", "GRAVITY_ENU",
    "ImuSample", "GnssFix", "RelativeBaseline", "HeightFix", "HeadingFix", "SharedState", "VEHICLES",
    "FilterOutput", "RelativeState", "VehicleEstimate",
    "HeaveComponent", "HeaveEstimate", "HeaveEstimator", "estimate_heave", "vertical_acceleration",
    "error_state", "nees", "nees_bounds",
]
