import dataclasses

import pytest

from get_jax.config import config_dict


@dataclasses.dataclass(frozen=True)
class _Cfg:
    speed_mps: float = 1.0
    name: str = "x"


def test_known_keys_pass_and_none_is_empty():
    assert config_dict(_Cfg, {"speed_mps": 2.0}, "demo") == {"speed_mps": 2.0}
    assert config_dict(_Cfg, None, "demo") == {}


def test_unknown_key_names_section_key_and_expected():
    with pytest.raises(ValueError, match=r"unknown demo keys \['sped_mps'\]; expected \['name'"):
        config_dict(_Cfg, {"sped_mps": 2.0}, "demo")
