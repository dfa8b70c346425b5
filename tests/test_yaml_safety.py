"""The YAML loader of every config (flexsat_gym.util.yaml_io.load): duplicate keys, alias expansion and
size are errors with the line(s) (issue cases S4, S5)."""

from __future__ import annotations

import resource
import time

import pytest
import yaml

from flexsat_gym.envs.config import ConfigError, load_config


def _yaml():
    from flexsat_gym.util import yaml_io as _yaml

    return _yaml

# a 272-byte "billion laughs": 9**7 (4.8 million) strings once the aliases are expanded
LAUGHS = "a: &a [lol,lol,lol,lol,lol,lol,lol,lol,lol]\n" + "".join(
    f"{n}: &{n} [{','.join([f'*{p}'] * 9)}]\n" for p, n in zip("abcdef", "bcdefg", strict=True))


def test_s4_duplicate_key_names_both_lines():
    y = _yaml()
    with pytest.raises(y.YamlError, match=r"duplicate key 'max_torque' at lines 2 and 4"):
        y.load("actuator:\n  max_torque: 1.0\n  delay_steps: 1\n  max_torque: 5.0\n")


def test_s4_duplicate_key_in_an_env_config_file(tmp_path):
    f = tmp_path / "dup.yaml"
    f.write_text("dt: 0.05\nreward:\n  effort_weight: 0.01\ndt: 0.1\n")
    with pytest.raises(ConfigError, match=r"dup\.yaml.*duplicate key 'dt' at lines 1 and 4"):
        load_config(str(f))


def test_s4_same_key_in_different_mappings_is_fine():
    data, lines = _yaml().load("a:\n  x: 1\nb:\n  x: 2\n")
    assert data == {"a": {"x": 1}, "b": {"x": 2}} and lines[("b", "x")] == 4


def test_s5_billion_laughs_is_refused_quickly(tmp_path):
    assert len(LAUGHS) < 300 and len(yaml.safe_load(LAUGHS)["g"]) == 9   # really the attack
    f = tmp_path / "laughs.yaml"
    f.write_text(LAUGHS)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match="more than .* nodes"):
        load_config(str(f))
    assert time.perf_counter() - t0 < 2.0            # was 7.6 s (10.5 s measured here)
    grown_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0) / 1024
    assert grown_mb < 100                            # was 1.15 GB


def test_s5_ordinary_aliases_still_work():
    data, _ = _yaml().load("base: &b {x: 1, y: 2}\nother:\n  <<: *b\n  y: 3\nlist: [*b, *b]\n")
    assert data["other"] == {"x": 1, "y": 3} and data["list"] == [{"x": 1, "y": 2}] * 2


def test_s5_file_size_is_bounded(tmp_path):
    f = tmp_path / "big.yaml"
    f.write_text("# padding\n" * 100_001)   # 1.1 MB
    with pytest.raises(ConfigError, match="limited to"):
        load_config(str(f))
    y = _yaml()
    with pytest.raises(y.YamlError, match="limited to"):
        y.load("x" * (y.MAX_BYTES + 1))


def test_syntax_error_has_the_line():
    y = _yaml()
    with pytest.raises(y.YamlError) as exc:
        y.load("a: 1\nb: [1, 2\n")
    assert exc.value.syntax and exc.value.line is not None


def test_read_text_names_the_file_and_why(tmp_path):
    from flexsat_gym.util.yaml_io import MAX_BYTES, ConfigFileError, read_text

    ok = tmp_path / "ok.yaml"
    ok.write_text("a: 1\n", encoding="utf-8")
    assert read_text(ok) == "a: 1\n"
    big = tmp_path / "big.yaml"
    big.write_bytes(b"#" * (MAX_BYTES + 1))
    with pytest.raises(ConfigFileError, match=rf"config file '.*big.yaml': more than {MAX_BYTES} bytes"):
        read_text(big)
    bad = tmp_path / "bad.yaml"
    bad.write_bytes(b"a: \xff\n")
    with pytest.raises(ConfigFileError, match="not a UTF-8 text file"):
        read_text(bad)
    with pytest.raises(ConfigFileError, match="cannot be read"):
        read_text(tmp_path / "missing.yaml")
