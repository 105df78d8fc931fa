"""Pure numpy control core: model scaling, pole-placement gains, incremental PI law."""
from sma_control.core.controller import (ControllerConfig, ControlStep, GainScheduledPI,
                                         validate_config)
from sma_control.core.model import ModelConfig
from sma_control.core.parameters import config_from_parameters, load_params_file

__all__ = ['ControllerConfig', 'ControlStep', 'GainScheduledPI', 'ModelConfig',
           'config_from_parameters', 'load_params_file', 'validate_config']
