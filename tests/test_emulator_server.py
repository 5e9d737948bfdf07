"""The emulator process: fault parsing, its configuration, and that it dies with its parent."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cablehaptics.device import paper_device
from cablehaptics.emulator.server import FAULTS, EmulatorConfig, parse_fault
from cablehaptics.errors import ConfigurationError


def test_parse_fault_reads_name_time_and_parameters():
    f = parse_fault("drive_fault@2.5:cable=1,code=0x2310")
    assert (f.name, f.at, f.params) == ("drive_fault", 2.5, {"cable": 1, "code": 0x2310})
    f = parse_fault("sensor_freeze:on=true")
    assert (f.name, f.at, f.params) == ("sensor_freeze", 0.0, {"on": True})
    assert parse_fault("sensor_delay@1:seconds=0.002").params == {"seconds": 0.002}


@pytest.mark.parametrize("text", ["nope", "drive_fault@x", "drive_fault@-1", "cable_cut:cable"])
def test_bad_faults_are_configuration_errors(text):
    with pytest.raises(ConfigurationError, match="--fault"):
        parse_fault(text)


@settings(deadline=None)  # no timing assertion: a loaded machine stalls any one example
@given(st.text(max_size=40))
def test_parse_fault_raises_only_configuration_errors(text):
    try:
        f = parse_fault(text)
    except ConfigurationError:
        return
    assert f.name in FAULTS and f.at >= 0


def test_the_default_emulator_plays_the_devices_encoders_and_torque_range():
    spec = paper_device()
    cfg = EmulatorConfig.default(spec)
    assert cfg.host == "127.0.0.1"
    assert cfg.counts_per_turn == (spec.reel.encoder_counts_per_turn,) * 4
    assert 3.0 * cfg.rated_torque >= spec.actuator.max_torque  # the drives' 3000 per mille


def test_a_hardware_file_with_the_sensor_elsewhere_is_refused(tmp_path):
    hw = tmp_path / "h.toml"
    hw.write_text('[hardware]\nbackend = "hardware"\n[hardware.sensor]\nhost = "10.0.0.2"\n'
                  '[hardware.drives]\nrated_torque = 0.5\n')
    with pytest.raises(ConfigurationError, match=r"hardware\.sensor\.host"):
        EmulatorConfig.from_hardware(hw, paper_device())


def test_the_emulator_dies_with_its_parent(tmp_path):
    """A parent starts `cablehaptics emulate`, prints the child's pid, and is SIGKILLed: the
    emulator exits by itself (PR_SET_PDEATHSIG / getppid polling)."""
    parent = textwrap.dedent("""
        import subprocess, sys
        p = subprocess.Popen([sys.executable, "-m", "cablehaptics.cli.main", "emulate",
                              "--can-port", "0", "--ft-port", "0", "--control-port", "0"],
                             stdout=subprocess.PIPE, text=True)
        assert p.stdout.readline().startswith("ready")
        print(p.pid, flush=True)
        import time
        time.sleep(600)
    """)
    env = dict(os.environ)
    proc = subprocess.Popen([sys.executable, "-c", parent], stdout=subprocess.PIPE, text=True,
                            env=env, cwd=tmp_path)
    try:
        child = int(proc.stdout.readline())
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline:
            try:
                os.kill(child, 0)
            except ProcessLookupError:
                break
            # a zombie re-parented to init is reaped by it; check its state
            try:
                with open(f"/proc/{child}/stat") as fh:
                    if fh.read().split(")")[-1].split()[0] == "Z":
                        break
            except FileNotFoundError:
                break
            time.sleep(0.05)
        else:
            os.kill(child, signal.SIGKILL)
            pytest.fail("the emulator outlived its parent")
    finally:
        proc.kill()
        proc.wait()
        proc.stdout.close()
