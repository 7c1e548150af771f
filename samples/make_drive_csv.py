"""Write a simulated drive as the text files an IMU logger and an LDV would give:
``imu.csv`` (time in ms, rates in deg/s and g, body forward-right-down) and ``ldv.csv``
(t, velocity, valid).  For the README's "Use your own data" example:

    ldv simulate drive --scenario short --seed 2 -o sim.h5
    python samples/make_drive_csv.py sim.h5          # writes imu.csv and ldv.csv
"""

import sys

import numpy as np

from nav.drive import load_drive

FRD = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])   # RFU <-> FRD


def main(path, imu_out="imu.csv", ldv_out="ldv.csv"):
    d = load_drive(path, parts=("imu", "ldv", "init"))
    dt = d.imu_dt
    w = np.degrees(d.dtheta / dt[:, None]) @ FRD
    f = d.dvel / dt[:, None] / 9.80665 @ FRD
    with open(imu_out, "w") as fh:
        fh.write("time_ms,gyro_x,gyro_y,gyro_z,acc_x,acc_y,acc_z\n")
        np.savetxt(fh, np.column_stack([d.imu_t * 1e3, w, f]), fmt="%.17g", delimiter=",")
    tr = d.ldv_track
    with open(ldv_out, "w") as fh:
        fh.write("t,velocity,valid\n")
        for t, v, ok in zip(tr.t, tr.velocity_mps, tr.valid):
            fh.write(f"{t:.6f},{v:.6f},{int(ok)}\n")
    print(f"written {imu_out} and {ldv_out}; start {d.init['lat_deg']:.6f} "
          f"{d.init['lon_deg']:.6f} {d.init['height_m']:.2f}, wavelength "
          f"{d.ldv_nominal['wavelength_m']:.4g} m, beam angle {d.ldv_nominal['beam_angle_deg']} deg")


if __name__ == "__main__":
    main(*sys.argv[1:])
