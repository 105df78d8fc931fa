"""
``hardware``: the real rig (NI DAQ or a serial microcontroller) as a managed node.

The shared rig behaviour (lifecycle, limits, watchdog, overload, topics,
diagnostics) is :class:`~sma_hw.nodes.rig_node.RigNode`; this module only
maps parameters to a driver and a calibration and adds the ``~/tare``
service.  ``autostart`` is false: a person (or a launch file) configures
and activates the node, so a rig never heats because a process started.
"""
from dataclasses import fields
from statistics import fmean
from typing import Dict, List, Optional, Type

from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from sma_control.rosutil.params import ParamSpec, Values
from sma_control.rosutil.runner import main_for, PER_SAMPLE_EXECUTOR
from sma_hw.backends import DriverRig
from sma_hw.calibration import Calibration
from sma_hw.drivers import registry
from sma_hw.drivers.base import DriverError, RigDriver
from sma_hw.nodes.rig_node import common_specs, RigNode

_CALIBRATION = ('force_gain', 'force_offset', 'current_gain', 'current_offset')


def driver_specs(drivers: Dict[str, Type[RigDriver]]) -> List[ParamSpec]:
    """One ``<driver>.<field>`` parameter per field of each driver's Options."""
    specs = []
    for name, cls in sorted(drivers.items()):
        for f in fields(cls.Options):
            specs.append(ParamSpec(f'{name}.{f.name}', f.default,
                                   f'[driver {name}] {f.metadata.get("doc", "")} '
                                   '(read at configure)', unit=f.metadata.get('unit', '')))
    return specs


def hardware_specs(drivers: Dict[str, Type[RigDriver]]) -> List[ParamSpec]:
    """Parameters of the hardware node beyond the common rig ones."""
    return [
        ParamSpec('driver', 'serial', f'rig driver: {" | ".join(sorted(drivers))} '
                  '(read at configure)', constraints=f'one of {sorted(drivers)}'),
        ParamSpec('force_gain', 1.0,
                  'load cell: newtons per signal unit (N/V for nidaqmx, N/count for serial)'),
        ParamSpec('force_offset', 0.0,
                  'load cell: signal at zero force (tare), in signal units; set by ~/tare'),
        # read-only like max_current: over the parameter service a larger gain would
        # turn max_current amperes into a larger real current behind every limit
        ParamSpec('current_gain', 1.0,
                  'current driver: command units per ampere (V/A for nidaqmx, counts/A for '
                  'serial)', read_only=True, constraints='> 0'),
        ParamSpec('current_offset', 0.0,
                  'current driver: command units at 0 A (V or counts)', read_only=True),
        ParamSpec('tare_samples', 20, 'readings averaged by ~/tare', value_range=(1, 10000)),
    ] + driver_specs(drivers)


PURPOSE = ('The real rig (driver:=serial for a microcontroller, nidaqmx for an NI DAQ) '
           "as a managed (lifecycle) node: it samples the load cell at sample_rate and "
           "publishes 'force' (N), applies each 'current_command' limited to [0, "
           "max_current] A and publishes 'current'. It starts unconfigured and never "
           "drives current until configured and activated (ros2 lifecycle set /hardware "
           'configure, then activate); ~/tare zeroes the load cell.')

#: every parameter, as the node declares them (drivers found at import)
SPECS = tuple(common_specs(autostart=False) + hardware_specs(registry.available()))


class HardwareNode(RigNode):
    """The rig node on a real driver."""

    def __init__(self, **node_kwargs) -> None:
        """Create the node; ``node_kwargs`` go to rclpy (context, parameter_overrides)."""
        self._drivers = registry.available()
        self._configure_only = ['driver', 'current_gain', 'current_offset'] + [
            s.name for s in driver_specs(self._drivers)]
        super().__init__('hardware', hardware_specs(self._drivers), autostart=False,
                         **node_kwargs)
        self.create_service(Trigger, '~/tare', self._on_tare)
        self.finish_startup()

    @staticmethod
    def calibration(values: Values) -> Calibration:
        """Return the calibration the parameters describe."""
        return Calibration(**{k: float(values[k]) for k in _CALIBRATION})

    def make_backend(self, values: Values) -> DriverRig:
        """Build the chosen driver with its ``<driver>.*`` settings."""
        cls = self._drivers[values['driver']]
        options = cls.Options(**{f.name: values[f'{cls.NAME}.{f.name}']
                                 for f in fields(cls.Options)})
        return DriverRig(cls(options), self.calibration(values), float(values['max_current']))

    def validate_extra(self, values: Values) -> Optional[str]:
        """Known driver, usable calibration, driver settings fixed while configured."""
        if values['driver'] not in self._drivers:
            return (f'unknown driver {values["driver"]!r}; available: '
                    f'{", ".join(sorted(self._drivers))}')
        problem = self.calibration(values).validate()
        if problem:
            return problem
        if self.backend is not None:
            for name in self._configure_only:
                if values[name] != self.params.values[name]:
                    return (f'{name} can only be changed while the node is unconfigured '
                            '(cleanup, set it, configure again)')
        return None

    def apply_extra(self, values: Values) -> None:
        """Use new load-cell calibration values at once (the rest force is taken afresh)."""
        if self.backend is not None:
            calibration = self.calibration(values)
            if calibration != self.backend.calibration and self.supervisor is not None:
                self.supervisor.heating.restart()   # forces in the old calibration
            self.backend.calibration = calibration

    def _on_tare(self, request: Trigger.Request, response: Trigger.Response):
        """Average tare_samples readings with no load and store them as force_offset."""
        if self.backend is None:
            response.success, response.message = False, 'not configured: configure first'
            return response
        if self.applied > 0.0:
            response.success = False
            response.message = (f'current is {self.applied:.4f} A: tare needs 0 A '
                                '(deactivate, or command 0 A)')
            return response
        n = int(self.params.values['tare_samples'])
        try:
            readings = [self.backend.driver.read() for _ in range(n)]
        except DriverError as exc:
            response.success, response.message = False, f'tare failed: {exc}'
            return response
        if any(r.saturated for r in readings):
            response.success, response.message = False, 'tare refused: load-cell ADC saturated'
            return response
        offset = fmean(r.signal for r in readings)
        result = self.set_parameters([Parameter('force_offset', Parameter.Type.DOUBLE,
                                                offset)])[0]
        if not result.successful:
            response.success, response.message = False, f'tare refused: {result.reason}'
            return response
        unit = self.backend.driver.UNITS[0]
        response.success = True
        response.message = (f'force_offset = {offset:.6g} {unit} (mean of {n} readings); '
                            'put it in your parameter file to keep it')
        self.get_logger().info(response.message)
        return response


main = main_for(HardwareNode, executor=PER_SAMPLE_EXECUTOR)
