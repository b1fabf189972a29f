"""The settings layer: each setting declared once, everything else derived from it."""

from __future__ import annotations

import dataclasses
import importlib
import math

import pytest
from support import REPO

from components import settings
from components.controller.config import ControllerConfig
from components.settings import ConfigError, parse_hostport

SHELLS = {
    "vision_bridge": "components.vision_bridge.main",
    "estimator": "components.estimator.main",
    "controller": "components.controller.main",
    "gateway": "components.gateway.main",
    "firmware_sim": "firmware_sim.main",
    "camera_sim": "firmware_sim.camera_main",
}


def _shell(name: str) -> settings.Shell:
    return importlib.import_module(SHELLS[name]).SHELL


@pytest.mark.parametrize("name", sorted(SHELLS))
def test_no_shell_writes_a_flag_by_hand(name):
    source = (REPO / (SHELLS[name].replace(".", "/") + ".py")).read_text()
    assert "add_argument" not in source and "argparse" not in source


def test_one_toml_reader_in_the_tree():
    places = [
        str(p.relative_to(REPO))
        for top in ("components", "firmware_sim", "deploy")
        for p in (REPO / top).rglob("*.py")
        if "tomllib.load" in p.read_text()
    ]
    assert places == ["components/settings.py"]


@pytest.mark.parametrize("name", sorted(SHELLS))
def test_each_declared_flag_is_in_help_with_its_unit_and_default(name):
    shell = _shell(name)
    actions = {o: a for a in shell.parser()._actions for o in a.option_strings}
    declared = list(settings._flags(shell.config_cls))
    if shell.options_cls is not None:
        declared += list(settings._flags(shell.options_cls))
    assert declared
    for _path, flag, (field, _hint, s) in declared:
        action = actions[settings._flag_name(flag, field.name)]
        if flag.help:
            assert action.help == flag.help.replace("%", "%%")
            continue
        assert action.help.startswith(s.help.replace("%", "%%"))
        if s.unit:
            assert f"[{s.unit}]" in action.help
        default = field.default
        if isinstance(default, float):
            assert f"(default {default:g})" in action.help
        elif isinstance(default, int | str) and not isinstance(default, bool) and default != "":
            assert f"(default {default})" in action.help


def test_flags_override_the_file_and_name_themselves_in_errors(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[controller]\nstale_ms = 90\nlaw = 'cta'\n[controller.gains]\nk1 = 2.0\n")
    shell = _shell("controller")
    config = shell.config(shell.parse(["--config", str(path), "--law", "sta", "--radius", "0.5"]))
    assert (config.law, config.stale_ms, config.trajectory_params) == ("sta", 90.0, {"radius": 0.5})
    assert config.gains == {"k1": 2.0}
    with pytest.raises(ConfigError) as exc:
        shell.config(shell.parse(["--config", str(path), "--stale-ms", "-1"]))
    assert str(exc.value) == "--stale-ms: controller.stale_ms must be > 0, got -1.0"
    path.write_text("[controller]\nstale_ms = -2\n")
    with pytest.raises(ConfigError) as exc:
        shell.config(shell.parse(["--config", str(path)]))
    assert str(exc.value) == f"{path}: controller.stale_ms must be > 0, got -2"


def test_nested_tables_name_the_whole_path(tmp_path):
    path = tmp_path / "fw.toml"
    path.write_text("[md25]\naccel = 11\n")
    shell = _shell("firmware_sim")
    with pytest.raises(ConfigError) as exc:
        shell.config(shell.parse(["--config", str(path)]))
    assert str(exc.value) == f"{path}: firmware_sim.md25.accel must be in [1, 10], got 11"
    with pytest.raises(ConfigError) as exc:
        shell.config(shell.parse(["--accel", "0"]))
    assert str(exc.value) == "--accel: firmware_sim.md25.accel must be in [1, 10], got 0"


def test_a_config_built_in_code_is_checked_as_one_read_from_a_file():
    with pytest.raises(ConfigError, match=r"^controller\.stale_ms must be > 0, got 0$"):
        ControllerConfig(stale_ms=0)
    with pytest.raises(ConfigError, match=r"^controller\.h must be a number, got True$"):
        ControllerConfig(h=True)
    with pytest.raises(ConfigError, match=r"^controller\.recovery must be one of"):
        ControllerConfig(recovery="never")
    assert ControllerConfig(h=1).h == 1.0 and isinstance(ControllerConfig(h=1).h, float)


def test_range_words_follow_the_declaration():
    @dataclasses.dataclass(frozen=True)
    class Example:
        a: float = settings.setting(0.5, help="a", minimum=0, below=1)
        b: int = settings.setting(1, help="b", above=0)
        c: tuple[float, float] = settings.setting((0.0, 0.0), help="c", maximum=2)

        def __post_init__(self) -> None:
            settings.check(self, "ex")

    with pytest.raises(ConfigError, match=r"^ex\.a must be in \[0, 1\), got 1$"):
        Example(a=1)
    with pytest.raises(ConfigError, match=r"^ex\.b must be > 0, got 0$"):
        Example(b=0)
    with pytest.raises(ConfigError, match=r"^ex\.b must be an integer, got 1\.5$"):
        Example(b=1.5)
    with pytest.raises(ConfigError, match=r"^ex\.c\[1\] must be <= 2, got 3$"):
        Example(c=[0, 3])
    with pytest.raises(ConfigError, match=r"^ex\.c\[0\] must be finite, got nan$"):
        Example(c=(math.nan, 0))
    assert Example(c=[1, 2]).c == (1.0, 2.0)


@pytest.mark.parametrize(
    ("text", "kw", "expected"),
    [
        ("127.0.0.1:3333", {}, ("127.0.0.1", 3333)),
        ("robot.local", {"default_port": 8888}, ("robot.local", 8888)),
        ("[::1]:7447", {}, ("::1", 7447)),
        ("fe80::1", {}, ("fe80::1", None)),
        ("127.0.0.1:0", {"port_zero": True}, ("127.0.0.1", 0)),
    ],
)
def test_one_hostport_parser(text, kw, expected):
    assert parse_hostport(text, **kw) == expected


@pytest.mark.parametrize(
    ("text", "kw"),
    [
        ("h:0", {}),
        ("h:65536", {}),
        ("h:+1", {}),
        (":80", {}),
        ("a b:1", {}),
        ("h", {"need_port": True}),
    ],
)
def test_bad_hostport_is_a_config_error_quoting_it(text, kw):
    with pytest.raises(ConfigError, match=repr(text).replace("+", r"\+")):
        parse_hostport(text, **kw)


def test_the_log_levels_are_one_list():
    from components import shell

    assert settings.log_level("debug") == "DEBUG"
    assert not hasattr(shell, "LOG_LEVELS")
    with pytest.raises(Exception, match="LOUD"):
        settings.log_level("LOUD")
