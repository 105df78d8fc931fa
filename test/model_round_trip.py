"""The round trip every wire model kind must survive: parameters, ``model.kind``, a file."""
from sma_control.core.controller_kinds import model_from_parameters
from sma_control.core.parameters import config_from_parameters, load_params_file
from sma_control.ident.param_file import params_text


def assert_round_trip(model, model_class, folder) -> None:
    """from_parameters(to_parameters(m)) == m directly, by model.kind and through YAML."""
    params = model.to_parameters()
    assert params['model.kind'] == model.kind
    assert model_class.from_parameters(params) == model
    assert model_from_parameters(params) == model
    assert config_from_parameters(params).model == model
    path = folder / 'model.yaml'
    path.write_text(params_text(params, ['round trip']))
    assert model_from_parameters(load_params_file(str(path))) == model
