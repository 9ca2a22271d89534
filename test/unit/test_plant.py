"""core.plant: the dfki model_parameters.yml files and the shipped identified designs."""

from dpend_ros.core.model import physics, plant
import pytest


def test_the_shipped_designs_hold_the_identified_numbers():
    c1 = plant.load_params('design_C.1/model_1.0')
    # From the dfki project's design_C.1/model_1.0/model_parameters.yml.
    assert (c1.m1, c1.m2, c1.l1, c1.l2) == (0.5234602302310271, 0.6255677234174437, 0.2, 0.3)
    assert (c1.r1, c1.r2, c1.I1, c1.I2) == (0.2, 0.25569305436052964, 0.031887199591513114,
                                            0.05086984812807257)
    assert (c1.Ir, c1.gr, c1.cf1, c1.cf2, c1.g) == (6.287203962819607e-05, 6.0, 0.16, 0.12,
                                                    9.81)
    assert (c1.friction_shape, c1.friction_velocity) == ('atan', 0.01)
    assert plant.torque_limits('design_C.1/model_1.0') == (10.0, 10.0)
    for design in plant.DESIGNS:
        assert isinstance(plant.load_params(design), physics.Params)


def test_overrides_win_over_the_file():
    # The simulation v2 leaderboard's plant: design C.1 model 1.0 without Ir, b and cf.
    v2 = plant.load_params('design_C.1/model_1.0', Ir=0.0, b1=0.0, b2=0.0, cf1=0.0, cf2=0.0)
    assert (v2.Ir, v2.b1, v2.cf2, v2.m1) == (0.0, 0.0, 0.0, 0.5234602302310271)


def test_a_file_by_path_and_what_it_lacks_keeps_the_defaults(tmp_path):
    path = tmp_path / 'model_parameters.yml'
    path.write_text('# a partial model\nm1: 0.5\nm2: 0.6   # kg\n\nl1: 0.2\nl2: 0.3\n')
    params = plant.load_params(str(path))
    assert (params.m1, params.m2, params.l1, params.l2) == (0.5, 0.6, 0.2, 0.3)
    assert params.r1 == 0.0 and params.g == physics.DEFAULT_G
    assert plant.torque_limits(str(path)) is None


@pytest.mark.parametrize('text, message', [
    ('m1 0.5\n', ":1: expected a line name: number, got 'm1 0.5'"),
    ('m1: 0.5\nmass: 1\n', ":2: unknown name 'mass'"),
    ('m1: 0.5\nm1: 0.6\n', ':2: m1 is given twice'),
    ('m1: heavy\n', ":1: m1 must be a finite number, got 'heavy'"),
    ('m1: .nan\n', ":1: m1 must be a finite number, got '.nan'"),
    ('m1: [0.5, 0.6]\n', ':1: m1 must be a finite number'),
    ('r1: 0.0\n', 'r1 must be > 0, got 0.0'),
    ('tl1: 5.0\n', 'give both torque limits tl1 and tl2, or neither'),
    ('m1: -1.0\n', 'm1 must be a finite number > 0'),
])
def test_a_bad_file_is_named_with_its_line(tmp_path, text, message):
    path = tmp_path / 'bad.yml'
    path.write_text(text)
    with pytest.raises(ValueError, match=message) as error:
        plant.plant_values(str(path))
    assert str(path) in str(error.value)


def test_a_missing_file_or_design_is_named(tmp_path):
    with pytest.raises(ValueError, match='cannot read the plant file .*nope.yml: No such'):
        plant.plant_values(str(tmp_path / 'nope.yml'))
    with pytest.raises(ValueError, match="no design 'design_Z.9/model_1.0'"):
        plant.design_path('design_Z.9/model_1.0')
