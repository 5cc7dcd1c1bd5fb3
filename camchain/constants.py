"""Physical constants, default parameters and tolerances, in one place (SI units)."""

import math

# --- Raspberry Pi Camera v2 (Sony IMX219), DOMAIN.md -----------------------------------
IMX219_PIXEL_M = 1.12e-6
IMX219_FOCAL_M = 3.04e-3
IMX219_FULL_PX = (3280, 2464)
# 640x480 is a 2x2-binned, cropped-to-4:3 mode; fx ≈ 530 px in air (DOMAIN.md).
RPI_V2_FX_AIR_640 = 530.0
WATER_REFRACTIVE_INDEX = 1.333
DEFAULT_RESOLUTION = (640, 480)

# --- Node hardware (thesis fig. 5.1; our design, see camchain/spec.py) -----------------
NODE_BODY_RADIUS_M = 0.030  # a cylinder about 60 mm across
NODE_BODY_LENGTH_M = 0.120
LED_RING_RADIUS_M = 0.028  # LEDs sit on a 28 mm radius on the node's back face
LED_PROUD_M = 0.002  # LED dome stands 2 mm proud of the back face
#: Every LED of a node design within this distance of the tether axis, so a node
#: passes the 150 mm access port with a margin (issue 10); a built or measured node
#: (manufacturing error) must at least fit the port itself.
MAX_LED_AXIS_DISTANCE_M = 0.070
PORT_RADIUS_M = 0.075
CAMERA_OFFSET_UP_M = 0.020  # camera sits above the tether exit on the front face
TETHER_RADIUS_M = 0.008  # 16 mm umbilical
# A hand-fitted node clamp (our guesses, as render/hardware.py's defaults): placed along the
# tether to 5 mm; the tether through it coaxial to 0.05°.
CLAMP_POSITION_SIGMA_M = 0.005
CLAMP_COAXIAL_SIGMA_RAD = math.radians(0.05)
VIEWS_AHEAD = 4  # each camera looks for the LED triplets of the next four nodes

# --- Default chain (issue 2) -------------------------------------------------------
DEFAULT_TETHER_LENGTH_M = 30.0
DEFAULT_SPACING_M = 1.0

# --- Power and cost (thesis eq. 5.1) -------------------------------------------------
POWER_PI_W = 0.85
POWER_CAMERA_W = 1.25
POWER_LED_W = 0.075
NODE_COST_GBP = 40.0
# Our assumption, not the thesis's: an LED held off the node's body (outside its 30 mm
# silhouette or forward of its back face) sits on a standoff or mast, a printed or
# aluminium arm with its lead and potting, priced at a round £2 each (`camchain design`).
STANDOFF_COST_GBP = 2.0

# --- Detection / estimation tolerances ----------------------------------------------
CENTROID_SIGMA_PX = 0.3  # default centroid noise when it cannot be measured
DEG = math.pi / 180.0

# --- Flex-sensor comparator (thesis ch. 4; owned by camchain/flex*.py) --------------
FLEX_SENSOR_LENGTH_M = 0.05537  # active length of the short flex sensor (§4.1.2)
FLEX_SENSOR_LENGTH_LONG_M = 0.09525  # the long flex sensor (§4.1.1)
FLEX_SEPARATION_M = 0.04463  # gap between sensors: one sensor every 10 cm (§4.3.2)
FLEX_LEAD_IN_M = 0.072  # straight piece from the base to the first sensor on the rig (§4.3)
FLEX_SIGMA_DEG = 3.10  # measured reading standard deviation (eq. 4.3)
FLEX_SENSOR_COST_GBP = 8.51  # per flex sensor (§4.1.1)
STRAIN_GAUGE_COST_GBP = 70.0  # cheapest long strain gauge (£70–£700+, §4.1.1)
FLEX_SENSOR_POWER_W = 0.6e-3  # P_s of eq. 4.19
FLEX_MCU_POWER_W = 5e-3  # P_m of eq. 4.19 (ATtiny26)

# --- LED drive / camera exposure (camchain/spec.py) -----------------------------------
# Radiant intensity of a node LED relative to the simulator's reference LED (whose core
# peaks at 2x full scale at 1 m in clear water). The exposure is set for the farthest
# node a camera must see: 4 m ahead in c = 1 /m water must still give a core of
# ~15 DN above the noise, so the nearest node (0.9 m) clips over a ~2.5 px core, which
# the chroma centroid tolerates (the clipped disc is symmetric).
LED_INTENSITY = 25.0
# A calibrated node's stated 1-σ per axis (camchain calib node measures LEDs to within
# 0.5 mm; 0.2 mm is its typical σ). The mount's defaults are 0: the nominal mount taken
# as exact unless a calibration (or --hardware-error) says how well it is known.
LED_CALIBRATION_SIGMA_M = 2e-4
