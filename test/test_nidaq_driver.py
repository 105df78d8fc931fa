"""
The NI-DAQmx driver's logic, against a FAKE of the nidaqmx API surface.

No NI-DAQmx runtime can be installed on this machine, so these tests put a
fake ``nidaqmx`` package into ``sys.modules``.  THE FAKE IS NOT NI's
LIBRARY: it only has the calls the driver makes (Task, ai/ao channel
creation, read, write, close, TerminalConfiguration, system.Device) and
records them, so the tests check what the driver asks of the device.
"""
import math
import sys
import types

from hypothesis import given, settings, strategies as st
import pytest

from sma_hw.backends import DriverRig
from sma_hw.calibration import Calibration
from sma_hw.drivers.base import DriverError
from sma_hw.drivers.nidaqmx import NidaqDriver, NidaqOptions


class FakeDaq:
    """FAKE device state shared by the fake tasks: an input voltage, recorded outputs."""

    def __init__(self) -> None:
        self.ai_voltage = 1.25
        self.ao_writes = []
        self.channels = []          # (kind, name, kwargs)
        self.closed = 0
        self.fail_read = False
        self.missing_device = False


def fake_nidaqmx(daq: FakeDaq) -> dict:
    """Build FAKE nidaqmx, nidaqmx.constants, nidaqmx.system modules around ``daq``."""
    class DaqError(Exception):
        pass

    class Channels:
        def __init__(self, kind):
            self.kind = kind

        def add_ai_voltage_chan(self, name, **kwargs):
            if daq.missing_device:
                raise DaqError('Device identifier is invalid. Device Specified: Dev9')
            daq.channels.append(('ai', name, kwargs))

        def add_ao_voltage_chan(self, name, **kwargs):
            if daq.missing_device:
                raise DaqError('Device identifier is invalid. Device Specified: Dev9')
            daq.channels.append(('ao', name, kwargs))

    class Task:
        def __init__(self, new_task_name=''):
            self.ai_channels = Channels('ai')
            self.ao_channels = Channels('ao')

        def read(self):
            if daq.fail_read:
                raise DaqError('-200279: The application is not able to keep up')
            return daq.ai_voltage

        def write(self, value):
            daq.ao_writes.append(value)

        def close(self):
            daq.closed += 1

    class TerminalConfiguration:
        DIFF = 'DIFF'
        RSE = 'RSE'

    class Device:
        def __init__(self, name):
            self.product_type = 'USB-6008'

    root = types.ModuleType('nidaqmx')
    root.Task = Task
    root.errors = types.SimpleNamespace(DaqError=DaqError)
    constants = types.ModuleType('nidaqmx.constants')
    constants.TerminalConfiguration = TerminalConfiguration
    system = types.ModuleType('nidaqmx.system')
    system.Device = Device
    return {'nidaqmx': root, 'nidaqmx.constants': constants, 'nidaqmx.system': system}


@pytest.fixture
def daq(monkeypatch):
    state = FakeDaq()
    for name, module in fake_nidaqmx(state).items():
        monkeypatch.setitem(sys.modules, name, module)
    return state


def test_open_creates_the_paper_channels_and_writes_zero_first(daq):
    driver = NidaqDriver(NidaqOptions(device='Dev1'))
    identity = driver.open()
    assert 'USB-6008 Dev1' in identity
    ao = [c for c in daq.channels if c[0] == 'ao'][0]
    ai = [c for c in daq.channels if c[0] == 'ai'][0]
    assert ao[1] == 'Dev1/ao0' and ao[2] == {'min_val': 0.0, 'max_val': 5.0}
    assert ai[1] == 'Dev1/ai0'
    assert ai[2] == {'terminal_config': 'DIFF', 'min_val': -10.0, 'max_val': 10.0}
    assert daq.ao_writes == [0.0]
    driver.close()
    assert daq.ao_writes[-1] == 0.0 and daq.closed == 2


def test_single_ended_input_option(daq):
    driver = NidaqDriver(NidaqOptions(ai_terminal='rse', ai_range=5.0, ai_channel='ai3'))
    driver.open()
    ai = [c for c in daq.channels if c[0] == 'ai'][0]
    assert ai[1] == 'Dev1/ai3' and ai[2]['terminal_config'] == 'RSE'
    assert driver.ai_bits == 11


def test_output_is_12_bit_and_clamped_to_0_5_volts(daq):
    driver = NidaqDriver(NidaqOptions())
    driver.open()
    step = 5.0 / 4095
    assert driver.command_step == pytest.approx(step)
    assert driver.write(2.5) == pytest.approx(round(2.5 / step) * step)
    assert driver.write(7.0) == 5.0
    assert driver.write(-1.0) == 0.0
    assert daq.ao_writes[-3:] == [pytest.approx(round(2.5 / step) * step), 5.0, 0.0]


@pytest.mark.parametrize('volts, saturated', [(1.25, False), (9.996, True), (-10.0, True),
                                              (9.99, False)])
def test_input_saturation_detected_near_the_rails(daq, volts, saturated):
    driver = NidaqDriver(NidaqOptions())
    driver.open()
    daq.ai_voltage = volts
    reading = driver.read()
    assert reading.signal == volts and reading.saturated is saturated


def test_device_errors_become_driver_errors_with_context(daq):
    driver = NidaqDriver(NidaqOptions())
    driver.open()
    daq.fail_read = True
    with pytest.raises(DriverError, match='NI-DAQmx read of ai0 failed: -200279'):
        driver.read()
    assert driver.stats()['nidaqmx_read_errors'] == 1


def test_unknown_device_fails_open_clearly(daq):
    daq.missing_device = True
    with pytest.raises(DriverError, match='could not open Dev9/ai0 / Dev9/ao0: Device'):
        NidaqDriver(NidaqOptions(device='Dev9')).open()


def test_bad_terminal_option_is_refused(daq):
    with pytest.raises(DriverError, match='ai_terminal must be one of'):
        NidaqDriver(NidaqOptions(ai_terminal='pseudo')).open()


def test_without_nidaqmx_installed_the_error_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, 'nidaqmx', None)   # import nidaqmx -> ImportError
    with pytest.raises(DriverError, match='pip install nidaqmx'):
        NidaqDriver(NidaqOptions()).open()


@settings(max_examples=300, deadline=None)
@given(max_current=st.floats(0.01, 0.5), gain=st.floats(1.0, 12.0),
       offset=st.floats(0.0, 0.5), request=st.floats(-1.0, 2.0))
def test_quantised_output_never_exceeds_max_current(max_current, gain, offset, request):
    daq = FakeDaq()
    modules = fake_nidaqmx(daq)
    saved = {k: sys.modules.get(k) for k in modules}
    sys.modules.update(modules)
    try:
        driver = NidaqDriver(NidaqOptions())
        driver.open()
        rig = DriverRig(driver, Calibration(current_gain=gain, current_offset=offset),
                        max_current)
        applied = rig.apply(request, 0.0)
    finally:
        for k, v in saved.items():
            if v is None:
                sys.modules.pop(k, None)
            else:
                sys.modules[k] = v
    written = daq.ao_writes[-1]
    assert (written - offset) / gain <= max_current + 1e-12
    assert 0.0 <= applied <= max_current + 1e-12
    if 0.0 <= request <= max_current and offset + gain * request <= 5.0:
        assert math.isclose(applied, request, abs_tol=driver.command_step / gain)
