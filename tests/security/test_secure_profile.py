"""The secure profile: every zenoh client presents its own certificate over TLS."""

from __future__ import annotations

from deploy.profile import load_profile, resolve_vars


def test_secure_profile_gives_each_component_its_own_certificate(certs):
    d, _ = certs
    profile = load_profile("secure")
    values = resolve_vars(profile, {"certs": str(d), "root": "/repo"})
    assert values["router"] == "tls/localhost:7447"
    for p in profile.processes:
        args = list(p.args)
        assert "--zenoh-config" in args, p.name
        cfg = args[args.index("--zenoh-config") + 1].format_map(values)
        if p.component == "router":
            assert cfg.endswith("zenoh/router.json5")
            assert "{router_listen}" in args
        else:
            assert cfg == f"{d}/zenoh/{p.component}.json5"
            assert args[args.index("--zenoh-mode") + 1] == "client"
            assert "{router}" in args
            # The rendered config presents the component's certificate, mTLS on.
            text = (d / "zenoh" / f"{p.component}.json5").read_text()
            assert f"{d}/{p.component}.pem" in text and "enable_mtls: true" in text
        assert (d / "zenoh" / cfg.rsplit("/", 1)[1]).is_file()
    assert all("tcp/" not in e for e in profile.bus.connect)
    # The launcher's own session presents the launcher certificate.
    assert profile.bus.zenoh_config.format_map(values) == f"{d}/zenoh/launcher.json5"
    assert (d / "zenoh" / "launcher.json5").is_file()
    assert resolve_vars(profile, {"root": "/repo"})["certs"] == "/repo/deploy/certs"
