"""copskin.io: atomic writes, dotted-key config overrides and the one recording schema's reader."""

import dataclasses

import numpy as np
import pytest

from copskin.io.configs import config_from_dict, config_to_dict, set_dotted
from copskin.io.files import atomic_path, atomic_write_text


def test_atomic_write_text_replaces_whole_files_and_leaves_nothing_on_error(tmp_path):
    p = tmp_path / "sub" / "a.yaml"
    atomic_write_text(p, "one")
    atomic_write_text(p, "two")
    assert p.read_text() == "two" and sorted(x.name for x in p.parent.iterdir()) == ["a.yaml"]
    with pytest.raises(RuntimeError):
        with atomic_path(p) as tmp:
            tmp.write_text("half")
            raise RuntimeError("killed")
    assert p.read_text() == "two" and sorted(x.name for x in p.parent.iterdir()) == ["a.yaml"]


def test_old_import_paths_are_the_same_objects():
    from copskin.rl import config as rl_config
    from copskin.tactile import geometry
    from copskin.tasks import config as task_config

    assert geometry.atomic_write_text is atomic_write_text
    assert rl_config.set_dotted is set_dotted
    assert task_config.config_to_dict is config_to_dict and task_config.config_from_dict is config_from_dict


@dataclasses.dataclass
class _Row:
    weight: float = 1.0
    scale: float | None = None


@dataclasses.dataclass
class _Cfg:
    n: int = 3
    rng: tuple[float, float] = (0.0, 1.0)
    row: _Row = dataclasses.field(default_factory=_Row)


def test_set_dotted_casts_and_recurses():
    c = _Cfg()
    set_dotted(c, "row.weight", 2)
    assert c.row.weight == 2.0 and isinstance(c.row.weight, float)
    set_dotted(c, "rng", [0.5, 0.75])
    assert c.rng == (0.5, 0.75)
    set_dotted(c, "row", {"weight": "3e-1", "scale": 0.25})  # a dict sets each key; YAML 1.1's "3e-1"
    assert c.row == _Row(0.3, 0.25)
    with pytest.raises(ValueError, match=r"config key 'row.wait': row has no field 'wait'; expected one of "
                                         r"\['weight', 'scale'\]"):
        set_dotted(c, "row.wait", 1.0)
    with pytest.raises(ValueError, match=r"config key 'n': expected a int, got 'x'"):
        set_dotted(c, "n", "x")
    assert config_from_dict(_Cfg, config_to_dict(c)) == c


def test_one_reader_reads_every_recording_kind(tmp_path):
    """A hardware log (append-only, killed mid-flush: unequal lengths), a sysid plan written
    atomically and a calibration recording: the low-level reader gives each one's complete
    rows, units, frames and attributes."""
    h5py = pytest.importorskip("h5py")
    from copskin.io.recording import SCHEMA, read_recording, write_atomic, write_dataset

    p = tmp_path / "log.h5"
    with h5py.File(p, "w") as f:
        f.attrs["schema"] = SCHEMA
        f.attrs["joint_names"] = ["a", "b"]
        write_dataset(f, "time", np.arange(5.0), "s")
        write_dataset(f, "q", np.ones((4, 2)), "rad")  # one row short: the writer died mid-flush
        write_dataset(f, "taxels", np.zeros((5, 3, 3)), "N", "sensor")
    rec = read_recording(p)
    assert rec.rows == 4 and rec["time"].tolist() == [0.0, 1.0, 2.0, 3.0]
    assert rec.units == {"time": "s", "q": "rad", "taxels": "N"} and rec.frames["taxels"] == "sensor"
    assert rec.joint_names == ("a", "b")
    with pytest.raises(ValueError, match="fields: \\['tau'\\] not in"):
        read_recording(p, fields=["tau"])
    with pytest.raises(ValueError, match="no recording at"):
        read_recording(tmp_path / "missing.h5")
    (tmp_path / "junk.h5").write_text("not hdf5")
    with pytest.raises(ValueError, match="not a readable HDF5 file"):
        read_recording(tmp_path / "junk.h5")
    # an atomic write that fails leaves the previous file
    with pytest.raises(RuntimeError):
        with write_atomic(p) as f:
            f.attrs["schema"] = "half"
            raise RuntimeError
    assert read_recording(p).rows == 4
    # the sysid writer and the calibration writer go through the same module
    from copskin.sysid.probes import make_plan
    from copskin.sysid.recording import write_plan

    plan = make_plan()
    write_plan(tmp_path / "plan.h5", plan)
    sp = read_recording(tmp_path / "plan.h5")
    np.testing.assert_array_equal(sp["q_target"], plan.q_target)
    assert sp.units["q_target"] == "rad" and sp.attrs["schema"] == SCHEMA


def test_plain_is_yaml_safe_data():
    import yaml

    from copskin.io.configs import plain

    d = plain({"a": np.arange(3, dtype=np.int64), 1: (np.float32(0.5), np.bool_(True)), "c": _Row(2.0),
               "m": np.eye(2)})
    assert d == {"a": [0, 1, 2], "1": [0.5, True], "c": {"weight": 2.0, "scale": None}, "m": [[1.0, 0.0], [0.0, 1.0]]}
    assert type(d["a"][0]) is int and type(d["1"][0]) is float and type(d["1"][1]) is bool
    assert yaml.safe_load(yaml.safe_dump(d)) == d
