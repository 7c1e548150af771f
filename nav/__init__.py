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

The LDV mount: the vehicle moves along the LDV's forward axis, which in body
coordinates is u = [sin(yaw) cos(pitch), cos(yaw) cos(pitch), sin(pitch)].
"""
