"""Every profile loads, is wired (each consumed key produced), and bad profiles are refused."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

from deploy.profile import (
    PROFILE_DIR,
    TOPICS,
    ConfigError,
    derived_vars,
    load_profile,
    resolve,
    resolve_vars,
)

PROFILES = sorted(PROFILE_DIR.glob("*.toml"))


def test_the_three_deployments_exist():
    assert {"sim", "real", "multihost"} <= {p.stem for p in PROFILES}


@pytest.mark.parametrize("path", PROFILES, ids=lambda p: p.stem)
def test_every_consumed_key_is_produced(path: Path):
    profile = load_profile(path)
    produced = {t for p in profile.processes for t in p.produces}
    for proc in profile.processes:
        assert set(proc.consumes) <= produced, proc.name
        assert set(proc.produces) | set(proc.consumes) <= TOPICS
    # The loop of DESIGN.md section 1 is closed: pose -> estimate -> command -> sent.
    assert {"vision/pose", "estimate", "cmd/wheels", "gateway/sent", "reference"} <= produced


@pytest.mark.parametrize("path", PROFILES, ids=lambda p: p.stem)
def test_every_entry_point_exists(path: Path):
    for proc in load_profile(path).processes:
        if proc.entry is None:
            continue
        module, func = proc.entry.split(":")
        spec = importlib.util.find_spec(module)
        assert spec is not None, f"{proc.name}: no module {module}"
        mod = importlib.import_module(module)
        assert callable(getattr(mod, func, None)), f"{proc.name}: no {proc.entry}"


@pytest.mark.parametrize("path", PROFILES, ids=lambda p: p.stem)
def test_every_template_resolves(path: Path):
    profile = load_profile(path)
    values = resolve_vars(profile, {"port": 17447, "law": "cta"})
    for proc in resolve(profile, values, sys.executable):
        assert not any("{" in a or "}" in a for a in proc.argv), proc.argv
        if "--robot" in proc.argv:  # a fleet's per-robot process carries its own robot's id
            assert proc.argv[proc.argv.index("--robot") + 1] == (proc.robot or "ddr1")


def test_sim_meets_on_the_port_and_derives_regulation_from_the_law():
    profile = load_profile("sim")
    assert profile.bus.mode == "peer"
    values = resolve_vars(profile, {"port": 17447, "law": "cta"})
    procs = {p.name: p for p in resolve(profile, values, "python")}
    assert next(p.spec.name for p in procs.values()) == "firmware-sim"
    fw = procs["firmware-sim"].argv
    assert fw[fw.index("--regulation") + 1] == "off"
    for p in procs.values():
        assert p.argv[p.argv.index("--connect") + 1] == "tcp/127.0.0.1:17447"
    values = resolve_vars(profile, {"law": "sta"})
    fw = resolve(profile, values, "python")[0].argv
    assert fw[fw.index("--regulation") + 1] == "on"
    assert fw[fw.index("--connect") + 1] == "tcp/127.0.0.1:7447"


def test_derived_vars_follow_the_relative_degree():
    assert derived_vars({"law": "sta"}) == {
        "regulation": "on",
        "kind": "velocity",
        "relative_degree": "1",
        "gains_file": "sim",
    }
    assert derived_vars({"law": "sta", "gains": "robust"})["gains_file"] == "robust"
    for law in ("cta", "twa", "ber"):
        assert derived_vars({"law": law})["regulation"] == "off"
    with pytest.raises(ConfigError, match="unknown law 'pid'"):
        derived_vars({"law": "pid"})


def test_real_has_no_emulators_and_multihost_has_host_groups():
    real = load_profile("real")
    assert "sim/truth" not in {t for p in real.processes for t in p.produces}
    assert all(not (p.entry or "").startswith("firmware_sim") for p in real.processes)
    multi = load_profile("multihost")
    assert multi.bus.mode == "client"
    assert set(multi.host_groups) == {"control", "vision", "emulators"}
    assert next(p.name for p in multi.select("control")) == "router"
    with pytest.raises(ConfigError, match="no host group 'kitchen'"):
        multi.select("kitchen")


GOOD = """
[vars]
robot = "r"
[[process]]
name = "a"
command = ["true"]
produces = ["estimate"]
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "p.toml"
    path.write_text(text)
    return path


def test_a_minimal_profile_loads(tmp_path: Path):
    profile = load_profile(write(tmp_path, GOOD))
    assert profile.process("a").ready == "alive" and profile.process("a").component == "a"


@pytest.mark.parametrize(
    "extra, message",
    [
        ('consumes = ["vision/pose"]', r"consumes \['vision/pose'\] that no process produces"),
        ('colour = "red"', r"unknown keys \['colour'\]"),
        ('args = ["{nope}"]', r"unknown template variable\(s\) \['nope'\]"),
        ('ready = "soon"', "ready: must be one of"),
        ('restart = "sometimes"', "restart: must be one of"),
        ("max_restarts = -1", "max_restarts: must be >= 0"),
        ("backoff_s = 0", "backoff_s: must be > 0"),
        ('ready = "tcp"', "needs ready_endpoint"),
    ],
)
def test_bad_profiles_are_refused_with_the_key(tmp_path: Path, extra: str, message: str):
    with pytest.raises(ConfigError, match=message):
        load_profile(write(tmp_path, GOOD + extra + "\n"))


def test_bad_topic_duplicate_name_and_missing_command_are_refused(tmp_path: Path):
    with pytest.raises(ConfigError, match="unknown topic 'estimates'"):
        load_profile(write(tmp_path, GOOD.replace('"estimate"', '"estimates"')))
    with pytest.raises(ConfigError, match=r"duplicate names \['a'\]"):
        load_profile(write(tmp_path, GOOD + GOOD.split("[vars]")[1].split('robot = "r"')[1]))
    with pytest.raises(ConfigError, match="exactly one of 'entry'"):
        load_profile(write(tmp_path, GOOD.replace('command = ["true"]', "")))
    with pytest.raises(ConfigError, match="no profile 'nonesuch'"):
        load_profile("nonesuch")


@pytest.mark.parametrize(
    "value, message",
    [
        ("0", "must be > 0 and finite"),
        ("-0.2", "must be > 0 and finite"),
        ("nan", "must be > 0 and finite"),
        ("inf", "must be > 0 and finite"),
        ('"0.2"', "must be"),
        ("true", "must be"),
    ],
)
def test_converge_bound_is_a_finite_positive_number(tmp_path: Path, value: str, message: str):
    with pytest.raises(ConfigError, match=r"\[profile\]\.converge_bound_m: " + message):
        load_profile(write(tmp_path, f"[profile]\nconverge_bound_m = {value}\n" + GOOD))


def test_converge_bound_is_optional_and_set_where_the_emulated_robot_runs(tmp_path: Path):
    assert load_profile(write(tmp_path, GOOD)).converge_bound_m is None
    assert (
        load_profile(write(tmp_path, "[profile]\nconverge_bound_m = 1\n" + GOOD)).converge_bound_m
        == 1.0
    )
    bounds = {p.stem: load_profile(p).converge_bound_m for p in PROFILES}
    assert bounds == {"sim": 0.2, "multihost": 0.2, "secure": 0.2, "real": None, "fleet": 0.2}


def test_a_set_of_an_unknown_variable_is_refused_naming_it_and_the_known_ones(tmp_path, capsys):
    from deploy.launcher import main

    args = ["sim", "--dry-run", "--run-dir", str(tmp_path)]
    assert main([*args, "--set", "espino_hots=10.0.0.7", "--set", "law=cta"]) == 2
    err = capsys.readouterr().err
    assert "--set of unknown variable(s) ['espino_hots']" in err
    assert "known: " in err and "espino_host" in err and "gateway_dest_port" in err
    assert "run_dir" in err and "regulation" in err  # launch and derived variables
    assert not (tmp_path / "logs").exists()
    # known ones pass: the profile's vars, CLI, launch and derived variables
    assert main([*args, "--set", "espino_host=10.0.0.7", "--set", "seed=4"]) == 0
    assert "--espino 10.0.0.7:8888" in capsys.readouterr().out


def test_an_unknown_host_group_is_refused_with_the_valid_names(tmp_path, capsys):
    from deploy.launcher import main

    assert main(["multihost", "--dry-run", "--host-group", "kitchen"]) == 2
    err = capsys.readouterr().err
    assert "no host group 'kitchen'; valid groups: control, vision, emulators" in err
    # a profile whose processes are all in the default group
    assert main(["sim", "--dry-run", "--host-group", "control"]) == 2
    err = capsys.readouterr().err
    assert "no host group 'control': every process of this profile is in the default group" in err
    assert "(valid: local)" in err and err.count("\n") == 1
    assert main(["sim", "--dry-run", "--host-group", "local"]) == 0


#: Every address a process binds or sends to, per profile run across hosts.
ADDRESS_VARS = ("router", "router_listen", "bridge_bind", "tuio_host", "espino_host", "espino_bind")


@pytest.mark.parametrize("name", ["multihost", "secure"])
def test_every_bound_or_sent_to_address_is_a_variable(name: str):
    profile = load_profile(name)
    assert set(ADDRESS_VARS) <= set(profile.vars)
    values = resolve_vars(profile, {"certs": "/c"})
    marked = {v: f"@{v}@" for v in ADDRESS_VARS}
    argv = {
        p.name: resolve(profile, {**values, **marked}, "py", p.host_group)
        for p in profile.processes
    }

    def words(proc: str) -> list[str]:
        return next(r for r in argv[proc] if r.name == proc).argv

    assert "@espino_bind@" in words("firmware-sim")
    assert "@bridge_bind@" in words("vision-bridge")
    assert "@tuio_host@" in words("camera-sim")
    assert any("@espino_host@" in w for w in words("gateway"))
    # No literal address is left in any command line: only the variables place processes.
    for proc in argv:
        assert not any("127.0.0.1" in w or "localhost" in w for w in words(proc)), words(proc)


def test_the_emulated_robot_is_tuned_alike_in_sim_multihost_and_secure():
    def tuning(name: str) -> dict[str, list[str]]:
        profile = load_profile(name)
        procs = resolve(profile, resolve_vars(profile, {"root": "/r", "certs": "/c"}), "py")
        keep = ("--config", "--px-per-m", "--accel", "--x", "--y", "--theta")
        return {
            p.spec.component: [
                f"{a} {b}" for a, b in zip(p.argv, p.argv[1:], strict=False) if a in keep
            ]
            for p in procs
            if p.spec.component != "router"
        }

    sim = tuning("sim")
    assert sim["controller"] == ["--config /r/deploy/config/controller-sim-sta.toml"]
    assert tuning("multihost") == sim
    # secure's --zenoh-config is its own; the tuning is the same.
    assert tuning("secure") == sim


def test_a_variable_set_twice_through_vars_from_is_refused(tmp_path: Path):
    text = GOOD.replace(
        '[vars]\nrobot = "r"',
        '[profile]\nvars_from = ["deploy/config/emulated.toml"]\n[vars]\npx_per_m = 300',
    )
    with pytest.raises(
        ConfigError, match=r"\[vars\].px_per_m: is already set by \[profile\].vars_from"
    ):
        load_profile(write(tmp_path, text))
    shared = load_profile(
        write(
            tmp_path,
            GOOD.replace(
                "[vars]", '[profile]\nvars_from = ["deploy/config/emulated.toml"]\n[vars]'
            ),
        )
    )
    assert shared.vars["px_per_m"] == "250" and shared.vars["robot"] == "r"
    with pytest.raises(ConfigError, match="cannot read"):
        load_profile(
            write(tmp_path, GOOD.replace("[vars]", '[profile]\nvars_from = ["nope.toml"]\n[vars]'))
        )


def test_each_process_is_a_role_declared_once(tmp_path: Path):
    """The profiles' processes all name a role of deploy/roles.toml; the role's args follow
    the table's, and the table's own keys win over the role's."""
    import tomllib

    from deploy.profile import load_roles

    roles = load_roles()
    tables = [t for path in PROFILES for t in tomllib.loads(path.read_text())["process"]]
    assert all("role" in t and "entry" not in t for t in tables)
    assert {t["role"] for t in tables} == set(roles)
    assert len(tables) > 3 * len(roles)  # each role serves several profiles
    path = tmp_path / "p.toml"
    path.write_text(
        '[vars]\nrobot = "r"\ncontroller_config = ""\nlaw = "sta"\ntrajectory = "circle"\n'
        '[[process]]\nrole = "estimator"\nproduces = []\nconsumes = []\n'
        '[[process]]\nrole = "controller"\nname = "ctl"\nconsumes = []\n'
        'args = ["--robot", "{robot}"]\n'
    )
    est, ctl = load_profile(path).processes
    assert (est.name, est.component, est.entry) == (
        "estimator",
        "estimator",
        "components.estimator.main:main",
    )
    assert (ctl.name, ctl.component, ctl.consumes) == ("ctl", "controller", ())
    assert ctl.args == ("--robot", "{robot}", *roles["controller"]["args"])
    path.write_text('[[process]]\nrole = "planner"\n')
    with pytest.raises(ConfigError, match="unknown role 'planner'"):
        load_profile(path)
