"""MAVProxy, a ground station skylap does not control, drives the SITL the way a pilot would.

MAVProxy (a test dependency, installed without its 3-D map's OpenCV and VTK: see the Makefile)
runs in a pseudo-terminal on the SITL's ground-station link while ``skylap fly goto`` uses the
offboard link. Its ``mode POSCTL`` fails against any PX4 (a MAVProxy 1.8.75 bug), so modes go by
``long DO_SET_MODE 1 <main> <sub>``, the route the README gives.
"""

import re
import subprocess
import sys
import time

import numpy as np
import pexpect
import pytest

from service.harness import running_sitl

pytestmark = pytest.mark.realtime

PROMPT_TIMEOUT = 20.0
NUMBER = r"(-?[\d.]+(?:e-?\d+)?)"


class GroundStation:
    def __init__(self, port: int, state_dir: str):
        self.child = pexpect.spawn(sys.executable, ["-m", "MAVProxy.mavproxy", "--master",
                                                    f"udpin:127.0.0.1:{port}", "--nowait",
                                                    "--default-modules=param,arm,mode,cmdlong,misc",
                                                    "--state-basedir", state_dir],
                                   encoding="utf-8", timeout=PROMPT_TIMEOUT, cwd=state_dir)
        self.transcript: list[str] = []

    def send(self, line: str, expect: str, timeout: float = PROMPT_TIMEOUT) -> re.Match:
        self.child.sendline(line)
        return self.expect(expect, timeout)

    def expect(self, pattern: str, timeout: float = PROMPT_TIMEOUT) -> re.Match:
        try:
            self.child.expect(pattern, timeout=timeout)
        finally:
            self.transcript.append(str(self.child.before) + str(self.child.after))
        return self.child.match

    def position(self) -> np.ndarray:
        match = self.send("status LOCAL_POSITION_NED", rf"x : {NUMBER}, y : {NUMBER}, z : {NUMBER}")
        return np.array([float(v) for v in match.groups()])

    def close(self) -> None:
        self.child.terminate(force=True)


@pytest.mark.long(19)
def test_mavproxy_lists_and_sets_parameters_arms_switches_modes_and_lands_in_place(tmp_path):
    with running_sitl() as sitl:
        port = sitl.ports["gcs_remote_port"]
        sitl.gcs.close()  # MAVProxy takes the ground-station port
        gcs = GroundStation(port, str(tmp_path))
        try:
            gcs.expect("online system 1")
            count = int(gcs.send("param fetch", r"Received (\d+) parameters").group(1))
            assert count >= 8
            gcs.send("param show COM_OF_LOSS_T", r"COM_OF_LOSS_T\s+1\.0")
            gcs.send("param set COM_OF_LOSS_T 0.8", r"COM_OF_LOSS_T\s+0\.8")  # the SITL's PARAM_VALUE
            gcs.send("param show MPC_THR_HOVER", r"MPC_THR_HOVER\s+0\.49")
            gcs.send("arm throttle", r"\nARMED")
            gcs.send("long DO_SET_MODE 1 3 0", r"POSCTL>")
            gcs.send("long DO_SET_MODE 1 4 3", r"LOITER>")  # MAVProxy's name for PX4's HOLD
            gcs.send("disarm", r"DISARMED")
            # The companion takes off, flies and hands back in HOLD; the pilot lands it.
            flight = subprocess.run([sys.executable, "-m", "service.cli", "fly", "goto", "2,1,-3",
                                     "--connect", sitl.connect, "--hold", "1", "--no-land", "--no-zenoh",
                                     "--log-dir", str(tmp_path / "logs"), "-v"],
                                    capture_output=True, text=True, timeout=90)
            assert flight.returncode == 0, flight.stderr[-2000:]
            assert "COM_OF_LOSS_T = 0.80 s" in flight.stderr  # the daemon reads what MAVProxy set
            gcs.expect(r"LOITER>")
            time.sleep(0.5)
            entered = gcs.position()
            gcs.send("long DO_SET_MODE 1 4 6", r"LAND>")
            gcs.expect(r"DISARMED", timeout=30)
            landed = gcs.position()
        finally:
            gcs.close()
    assert np.linalg.norm(entered - [2, 1, -3]) < 0.3, entered
    assert np.linalg.norm(landed[:2] - entered[:2]) < 0.2, (entered, landed)  # PX4 lands where it is
    assert landed[2] > -0.1, landed
