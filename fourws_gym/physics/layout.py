"""Index layout of the packed parameter, state and output arrays used by the numba kernels.

The kernels take plain float64 arrays so that one compiled code path serves one vehicle and
thousands (``(N, NP)`` parameter rows, ``(N, NX)`` states). The dataclasses in
:mod:`fourws_gym.params` pack themselves into these rows with ``to_array()``.
"""

from __future__ import annotations

# --- vehicle parameter row (VehicleParams.to_array) -----------------------------------
P_M = 0  # mass [kg]
P_IZ = 1  # yaw moment of inertia [kg m^2]
P_A = 2  # CoG to front axle [m]
P_B = 3  # CoG to rear axle [m]
P_H = 4  # CoG height [m]
P_TRACK = 5  # track width [m]
P_CF = 6  # front axle cornering stiffness [N/rad], positive
P_CR = 7  # rear axle cornering stiffness [N/rad], positive
P_KXF = 8  # front axle longitudinal slip stiffness [N/unit slip] (UniTire)
P_KXR = 9  # rear axle longitudinal slip stiffness [N/unit slip] (UniTire)
P_E = 10  # UniTire curvature factor E [-]
P_SPLIT = 11  # share of the longitudinal force on the front axle [-]
P_ROLLF = 12  # share of the lateral load transfer on the front axle [-]
P_MODEL = 13  # 0 single track, 1 two track
P_TIRE = 14  # 0 linear, 1 brush, 2 UniTire
P_RATIO = 15  # steering ratio, steering wheel angle / road-wheel angle [-]
P_VMIN = 16  # minimum speed of the model [m/s]
P_RMAX = 17  # rear steer angle limit [rad]
P_RRATE = 18  # rear steer rate limit [rad/s]
P_RTAU = 19  # rear steer time constant [s]
P_OMAX = 20  # front overlay angle limit [rad]
P_ORATE = 21  # front overlay rate limit [rad/s]
P_OTAU = 22  # front overlay time constant [s]
P_MMAX = 23  # active yaw moment limit [N m]
P_MRATE = 24  # active yaw moment rate limit [N m/s]
P_MTAU = 25  # active yaw moment time constant [s]
P_BSPLIT = 26  # share of the braking force on the front axle [-]
P_DFMAX = 27  # the steering rack's end stop: largest front road-wheel angle from the driver [rad]
NP = 28

MODEL_SINGLE_TRACK = 0
MODEL_TWO_TRACK = 1
TIRE_LINEAR = 0
TIRE_BRUSH = 1
TIRE_UNITIRE = 2

# --- plant state row -----------------------------------------------------------------
X_VX = 0  # longitudinal speed [m/s]
X_VY = 1  # lateral speed [m/s]
X_R = 2  # yaw rate [rad/s]
X_X = 3  # global x position [m]
X_Y = 4  # global y position [m]
X_PSI = 5  # heading [rad]
NX = 6

# --- actuator state row --------------------------------------------------------------
A_OVERLAY = 0  # front steer overlay [rad]
A_REAR = 1  # rear steer angle [rad]
A_MZ = 2  # active yaw moment [N m]
NA = 3

# --- diagnostic output row (plant_outputs) -------------------------------------------
O_AY = 0  # lateral acceleration [m/s^2]
O_AX = 1  # longitudinal acceleration [m/s^2]
O_ALPHA_F = 2  # front slip angle [rad]
O_ALPHA_R = 3  # rear slip angle [rad]
O_FYF = 4  # front axle lateral force [N]
O_FYR = 5  # rear axle lateral force [N]
O_FZF = 6  # front axle load [N]
O_FZR = 7  # rear axle load [N]
O_FXF = 8  # front axle longitudinal force [N]
O_FXR = 9  # rear axle longitudinal force [N]
O_MZ = 10  # yaw moment on the body from the actuator: single track M_z, two track the tires' M_D
# (seed 001 eq. 8), which also holds unequal left/right drive forces (can exceed the actuator) [N m]
O_BETA = 11  # sideslip angle v_y / v_x [rad]
O_CAPF = 12  # front axle lateral capacity, sum of mu F_z kappa over its wheels [N]
O_CAPR = 13  # rear axle lateral capacity [N]
NO = 14
