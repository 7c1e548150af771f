"""Write ``capture_small.h5`` as an oscilloscope would export it: a Tektronix MSO-style CSV.

The header lines a Tektronix MSO/DPO writes (model, record length, sample
interval, units, ``TIME,CH1``), then one ``time,volts`` row per sample with
the scope's printed precision (time to 7 significant digits, volts to 6).
No LDV metadata: the wavelength and beam angle come from the command line,
as they would for a real scope export::

    python samples/make_scope_csv.py scope.csv
    ldv process scope.csv -o track.h5 --wavelength 1.55e-6 --beam-angle 80
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from ldvsig.capture import open_capture


def main(out, src=Path(__file__).with_name("capture_small.h5")):
    with open_capture(src) as rd, open(out, "w", encoding="ascii", newline="\r\n") as fp:
        i = rd.info
        dt = 1.0 / i.sample_rate_hz
        fp.write("Model,MSO44\nFirmware Version,2.0.3\n\nWaveform Type,ANALOG\n"
                 "Point Format,Y\nHorizontal Units,s\nHorizontal Scale,0.03\n"
                 "Horizontal Delay,0.15\n"
                 f"Sample Interval,{dt:.6e}\nRecord Length,{i.n_samples}\n"
                 "Gating,0.0% to 100.0%\nProbe Attenuation,1\nVertical Units,V\n"
                 "Vertical Offset,0.0\nVertical Scale,0.05\nVertical Position,0.0\n,\n,\n,\n"
                 "Label,\nTIME,CH1\n")
        for a, v in rd.iter_chunks(1 << 16):
            t = i.start_time_s + (a + np.arange(len(v))) * dt
            fp.write("\n".join(f"{x:.6e},{y:.5e}" for x, y in zip(t.tolist(), v.tolist(),
                                                                  strict=True)))
            fp.write("\n")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "scope.csv")
