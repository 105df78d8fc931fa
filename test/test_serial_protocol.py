"""The serial line protocol and driver against the rig emulator on a real pty."""
import time

import pytest

from sma_hw.drivers import registry
from sma_hw.drivers.base import DriverError
from sma_hw.drivers.serial_line import SerialLineDriver, SerialOptions
from sma_hw.emulator import Faults, RigEmulator
from sma_hw.serial_protocol import FrameError, LineSplitter, MAX_LINE, decode, encode


def test_encode_decode_round_trip_with_nmea_checksum():
    frame = encode('F', 12, 3885, 0)
    assert frame == b'$F,12,3885,0*5F\n'   # XOR of the body bytes, NMEA style
    decoded = decode(frame)
    assert decoded.kind == 'F' and decoded.fields == ('12', '3885', '0')
    assert decoded.seq() == 12


@pytest.mark.parametrize('line', [
    b'F,1,2,3*00\n',            # no start
    b'$F,1,2,3\n',              # no checksum
    b'$F,1,2,3*ZZ\n',           # bad digits
    b'$F,1,2,4*' + encode('F', 1, 2, 3)[-3:],  # checksum of another body
])
def test_invalid_lines_are_refused(line):
    with pytest.raises(FrameError):
        decode(line)


def test_garbage_before_a_frame_is_skipped():
    good = encode('I', 7, 100)
    assert decode(b'\x00\xff#noise$$x' + good).fields == ('7', '100')
    assert decode(good.replace(b'\n', b'\r\n')).kind == 'I'


def test_splitter_drops_overlong_garbage_but_keeps_following_frames():
    split = LineSplitter()
    assert split.feed(b'x' * (MAX_LINE + 10)) == []
    assert split.overflows == 1
    lines = split.feed(encode('H', 1, 5) + b'partial')
    assert [decode(x).kind for x in lines] == ['H']
    assert split.feed(b'\n') == [b'partial']


def test_registry_finds_both_drivers_by_name():
    drivers = registry.available()
    assert {'serial', 'nidaqmx'} <= set(drivers)
    with pytest.raises(ValueError, match='available: nidaqmx, serial'):
        registry.driver_class('phidgets')


@pytest.fixture
def emulator():
    with RigEmulator('paper_rig', seed=3) as emu:
        yield emu


def open_driver(port: str, **kw) -> SerialLineDriver:
    driver = SerialLineDriver(SerialOptions(port=port, **kw))
    driver.open()
    return driver


def test_driver_identifies_reads_and_sets_current(emulator):
    driver = SerialLineDriver(SerialOptions(port=emulator.port))
    identity = driver.open()
    assert 'sma-emulator' in identity and 'DAC 0..4095' in identity
    assert emulator.last_received_current == 0.0        # open writes 0 first
    reading = driver.read()
    preload = (reading.signal - emulator.scales.adc_zero) / emulator.scales.counts_per_newton
    assert preload == pytest.approx(2.89, abs=0.1)
    assert not reading.saturated
    assert driver.write(1638.0) == 1638.0
    assert emulator.current == pytest.approx(0.2, abs=1e-3)
    assert driver.quantize(5000.7) == 4095.0 and driver.quantize(-3) == 0.0
    assert driver.heartbeat() >= 0
    driver.close()
    time.sleep(0.1)
    assert emulator.last_received_current == 0.0        # close writes 0 too
    driver.close()                                      # twice is fine


def test_noisy_line_is_survived_and_counted():
    faults = Faults(garbage=0.1, drop=0.05, corrupt=0.05)
    with RigEmulator('paper_rig', faults=faults, fault_seed=5) as emu:
        driver = open_driver(emu.port, timeout=0.02, retries=3)
        failures = 0
        for _ in range(150):
            try:
                driver.read()
            except DriverError:
                failures += 1
        stats = driver.stats()
        driver.close()
    assert failures <= 2
    assert stats['serial_timeouts'] > 0 and stats['serial_retries'] > 0
    assert stats['serial_bad_frames'] > 0


def test_late_reply_to_an_old_request_is_discarded(emulator):
    driver = open_driver(emulator.port)
    # a reply for a request that is not the current one, e.g. after a timeout
    emulator.inject(encode('F', 60000, 9999, 0))
    reading = driver.read()
    assert reading.signal != 9999.0
    assert driver.stats()['serial_stale_replies'] == 1
    driver.close()


def test_rig_error_reports_are_recorded(emulator):
    driver = open_driver(emulator.port)
    emulator.report_error('FAULT', 'driver overtemperature')
    driver.read()
    assert driver.stats()['serial_rig_errors'] == 1
    assert driver.stats()['serial_last_rig_error'] == 'FAULT,driver overtemperature'
    driver.close()


def test_saturated_adc_is_flagged(emulator):
    driver = open_driver(emulator.port)
    emulator.saturate = True
    assert driver.read().saturated
    driver.close()


def test_silent_line_gives_a_clear_error():
    with RigEmulator('paper_rig', faults=Faults(drop=1.0)) as emu:
        driver = SerialLineDriver(SerialOptions(port=emu.port, timeout=0.01, retries=1))
        with pytest.raises(DriverError, match='no rig answers on .* at 115200 baud'):
            driver.open()


def test_missing_port_gives_a_clear_error():
    driver = SerialLineDriver(SerialOptions(port='/dev/does-not-exist'))
    with pytest.raises(DriverError, match="cannot open serial port '/dev/does-not-exist'"):
        driver.open()


def test_emulator_firmware_watchdog_switches_off_a_silent_host():
    with RigEmulator('paper_rig', rig_timeout=0.2) as emu:
        driver = open_driver(emu.port)
        driver.write(2000.0)
        assert emu.current > 0.2
        time.sleep(0.5)                     # host silent, e.g. killed with SIGKILL
        assert emu.current == 0.0 and emu.watchdog_trips == 1
        driver.read()
        assert 'WATCHDOG' in driver.stats()['serial_last_rig_error']
        driver.close()


def test_a_third_driver_is_one_new_file(tmp_path, monkeypatch):
    (tmp_path / 'loopback_rig.py').write_text(
        'from dataclasses import dataclass\n'
        'from sma_hw.drivers.base import Reading, RigDriver\n\n\n'
        '@dataclass(frozen=True)\n'
        'class LoopbackOptions:\n'
        '    gain: float = 2.0\n\n\n'
        'class LoopbackDriver(RigDriver):\n'
        '    NAME = "loopback"\n'
        '    Options = LoopbackOptions\n'
        '    value = 0.0\n'
        '    def open(self): return "loopback"\n'
        '    def read(self): return Reading(self.value * self.options.gain, False)\n'
        '    def quantize(self, command): return command\n'
        '    def write(self, command):\n'
        '        self.value = command\n'
        '        return command\n'
        '    def close(self): pass\n')
    monkeypatch.setattr(registry._package, '__path__',
                        list(registry._package.__path__) + [str(tmp_path)])
    cls = registry.driver_class('loopback')
    driver = cls(cls.Options())
    driver.write(1.5)
    assert driver.read().signal == 3.0
    from sma_hw.nodes.hardware_node import driver_specs
    assert 'loopback.gain' in [s.name for s in driver_specs(registry.available())]


def test_emulator_runs_as_a_module_and_serves_the_driver():
    import subprocess
    import sys
    proc = subprocess.Popen([sys.executable, '-m', 'sma_hw.emulator', '--seed', '4'],
                            stdout=subprocess.PIPE, text=True)
    try:
        first = proc.stdout.readline()
        assert first.startswith('rig emulator on /dev/')
        port = first.split()[-1]
        hint = proc.stdout.readline()
        assert f'serial.port:={port}' in hint and 'current_gain:=8190' in hint
        driver = open_driver(port)
        assert 3000 < driver.read().signal < 5000          # preload around 2.9 N
        driver.close()
    finally:
        proc.terminate()
        proc.wait(10)
