"""nav: strapdown inertial navigation aided by LDV velocity.

Frames and units (``shared/spec/formats.md``)
---------------------------------------------
n   navigation frame: East-North-Up (ENU), WGS-84 ellipsoid
b   body frame: x right, y forward, z up (RFU), fixed to the IMU
e   earth-centred earth-fixed; i inertial

Names say their frame: ``vel_n`` (m/s, ENU), ``mat_nb`` (DCM taking b-frame
vectors to n, i.e. C_b^n), ``omega_ie_n`` (rad/s).  Attitude angles are pitch
(nose up +), roll (right side down +) and heading (clockwise from true north,
0..360 deg).  Positions are latitude and longitude in rad inside (deg in
files) and height in m.  IMU samples are increments over the interval ending
at ``t``: ``dtheta`` (rad) and ``dvel`` (m/s) in b.  Stacks are (n, 3) and
(n, 3, 3).  SI units inside.

The LDV (spec: "LDV frame", "LDV beam and reading"): its forward and up axes in
body coordinates are u = [sin(yaw) cos(pitch), cos(yaw) cos(pitch), sin(pitch)] and
w = [-sin(yaw) sin(pitch), -cos(yaw) sin(pitch), cos(pitch)]; the head at the lever
arm r moves at v_L = v_b + omega_eb^b x r and a beam at theta reads
(1 + k)(u . v_L -+ tan(theta) w . v_L) (forward / aft beam), a frame tagged t
measuring the interval centred on t - latency.  The drive simulator that makes data
with this physics lives apart, in :mod:`nav.sim`.
"""
