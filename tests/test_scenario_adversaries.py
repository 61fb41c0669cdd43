"""The [[ego]] adversary schema (issue #13): parsed strictly, carried onto scenes and cell ids."""

from __future__ import annotations

from pathlib import Path

import pytest

from sncosim.config import ADVERSARY_KINDS, ConfigError
from sncosim.runner.spec import Cell
from sncosim.scenario import load_scenes
from tests.toml_text import toml_value

REPO = Path(__file__).resolve().parents[1]


def _write(tmp_path, ego_extra: str) -> str:
    path = tmp_path / "adv.toml"
    path.write_text(
        f'name = "adv"\nnetwork = {toml_value(str(REPO / "networks/intersection/intersection.net.xml"))}\n'
        f'seeds = [1]\nwarmup_s = 30.0\n[[ego]]\nroute = ["N_in", "S_out"]\n{ego_extra}\n')
    return str(path)


def test_adversaries_and_entry_warmup_reach_the_scene(tmp_path):
    path = _write(tmp_path, 'warmup_s = 41.5\nlabel = "N straight, late green"\n'
                            '[[ego.adversaries]]\nkind = "red_light_runner"\nintensity = 0.8\ntrigger_tta_s = 2.2\n'
                            'params = { speed_mps = 12.0 }\n')
    (scene,) = load_scenes(path)
    assert scene.warmup_s == 41.5 and scene.label == "N straight, late green"
    (adv,) = scene.adversaries
    assert (adv.kind, adv.intensity, adv.trigger_tta_s, adv.params) == ("red_light_runner", 0.8, 2.2,
                                                                        (("speed_mps", 12.0),))
    assert adv.label == "red_light_runner@0.8"
    plain = _write(tmp_path, "")
    (bare,) = load_scenes(plain)
    assert bare.warmup_s == 30.0 and bare.adversaries == ()
    assert Cell(scene, "idm").cell_id != Cell(bare, "idm").cell_id


@pytest.mark.parametrize("extra, key", [
    ('[[ego.adversaries]]\nkind = "alien_invasion"\n', "ego[0].adversaries[0].kind"),
    ('[[ego.adversaries]]\nkind = "cut_in"\nintensity = 1.5\n', "ego[0].adversaries[0].intensity"),
    ('[[ego.adversaries]]\nkind = "cut_in"\nspeed = 3.0\n', "ego[0].adversaries[0].speed"),
])
def test_bad_adversaries_are_one_line_errors_naming_the_key(tmp_path, extra, key):
    path = _write(tmp_path, extra)
    with pytest.raises(ConfigError) as e:
        load_scenes(path)
    msg = str(e.value)
    assert "\n" not in msg and path in msg and key in msg, msg


def test_kinds_are_unique():
    assert len(set(ADVERSARY_KINDS)) == len(ADVERSARY_KINDS) == 10
