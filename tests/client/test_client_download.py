"""``download``: sha256 and size checks, resume after a dropped connection and from a
``.part`` left by an earlier call (Range + If-Range), and restarts when resuming is unsafe."""

from __future__ import annotations

import hashlib
import json
import xml.etree.ElementTree as ET

import pytest

import cem_client
from cem_client import CemClient
from fake_ogc import BASE


def finished(fake):
    return fake.add_job([("successful", 100)])


def output_gets(fake):
    return [r for r in fake.requests if r.url.path.endswith("/results/trajectory")]


def leave_part(tmp_path, fake, data: bytes, validator='"v1"', sha=None):
    target = tmp_path / "run.h5"
    (tmp_path / "run.h5.part").write_bytes(data)
    sha = sha or hashlib.sha256(fake.trajectory).hexdigest()
    (tmp_path / "run.h5.part.json").write_text(json.dumps({"sha256": sha, "validator": validator}))
    return target


def test_download_verifies_and_leaves_no_partial_file(fake, tmp_path):
    job = finished(fake)
    with CemClient(BASE, transport=fake.transport()) as cem:
        path = cem.download(job.id, path=tmp_path)
    assert path == tmp_path / f"{job.id}-trajectory.h5"
    assert path.read_bytes() == fake.trajectory
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]


def test_dropped_connection_resumes_with_range_and_if_range(fake, sleeps, tmp_path):
    fake.cut_first_download = True  # the first answer stops halfway with a ReadError
    job = finished(fake)
    with CemClient(BASE, transport=fake.transport()) as cem:
        path = cem.download(job.id, path=tmp_path / "run.h5")
    assert path.read_bytes() == fake.trajectory
    first, second = output_gets(fake)
    assert "range" not in first.headers
    half = len(fake.trajectory) // 2
    assert second.headers["range"] == f"bytes={half}-"
    assert second.headers["if-range"] == '"v1"'
    assert len(sleeps) == 1


def test_partial_file_from_an_earlier_call_is_resumed(fake, tmp_path):
    job = finished(fake)
    target = leave_part(tmp_path, fake, fake.trajectory[:3000])
    with CemClient(BASE, transport=fake.transport()) as cem:
        assert cem.download(job.id, path=target).read_bytes() == fake.trajectory
    (get,) = output_gets(fake)
    assert get.headers["range"] == "bytes=3000-" and get.headers["if-range"] == '"v1"'
    assert not (tmp_path / "run.h5.part.json").exists()


def test_changed_validator_gets_the_whole_file(fake, tmp_path):
    job = finished(fake)
    target = leave_part(tmp_path, fake, b"x" * 3000, validator='"old"')
    with CemClient(BASE, transport=fake.transport()) as cem:
        assert cem.download(job.id, path=target).read_bytes() == fake.trajectory
    assert len(output_gets(fake)) == 1  # the server ignored the Range: 200 with everything


def test_corrupt_partial_bytes_restart_from_zero_once(fake, tmp_path):
    job = finished(fake)
    target = leave_part(tmp_path, fake, b"x" * 3000)  # same validator, wrong bytes
    with CemClient(BASE, transport=fake.transport()) as cem:
        assert cem.download(job.id, path=target).read_bytes() == fake.trajectory
    first, second = output_gets(fake)
    assert "range" in first.headers and "range" not in second.headers


def test_partial_of_another_file_is_discarded(fake, tmp_path):
    job = finished(fake)
    target = leave_part(tmp_path, fake, fake.trajectory[:3000], sha="0" * 64)
    with CemClient(BASE, transport=fake.transport()) as cem:
        assert cem.download(job.id, path=target).read_bytes() == fake.trajectory
    assert "range" not in output_gets(fake)[0].headers


def test_resume_false_starts_over(fake, tmp_path):
    job = finished(fake)
    target = leave_part(tmp_path, fake, fake.trajectory[:3000])
    with CemClient(BASE, transport=fake.transport()) as cem:
        cem.download(job.id, path=target, resume=False)
    assert "range" not in output_gets(fake)[0].headers


def test_complete_partial_needs_no_request(fake, tmp_path):
    job = finished(fake)
    target = leave_part(tmp_path, fake, fake.trajectory)
    with CemClient(BASE, transport=fake.transport()) as cem:
        assert cem.download(job.id, path=target).read_bytes() == fake.trajectory
    assert output_gets(fake) == []


def test_wrong_bytes_from_the_server_raise_and_leave_nothing(fake, tmp_path, monkeypatch):
    job = finished(fake)
    real = fake.outputs

    def tampered(job_id):
        out = real(job_id)
        media, data = out["trajectory"]
        return {**out, "trajectory": (media, data[:-1] + b"\x00")}

    with CemClient(BASE, transport=fake.transport()) as cem:
        manifest = cem.results.manifest(job.id)  # the true sha256...
        monkeypatch.setattr(fake, "outputs", tampered)  # ...then the server sends other bytes
        monkeypatch.setattr(cem.results, "manifest", lambda _id: manifest)
        with pytest.raises(cem_client.DownloadCorrupt, match="sha256"):
            cem.download(job.id, path=tmp_path / "run.h5")
    assert list(tmp_path.iterdir()) == []


def _named(xmf):
    """The HDF5 file names an XDMF file refers to."""
    root = ET.parse(xmf).getroot()
    return {d.text.split(":")[0] for d in root.iter("DataItem") if d.get("Format") == "HDF"}


def test_trajectory_comes_with_a_sidecar_that_names_it(fake, tmp_path):
    job = finished(fake)
    with CemClient(BASE, transport=fake.transport()) as cem:
        h5, xmf = cem.download_trajectory(job.id, tmp_path / "mine.hdf5")
        assert (h5, xmf) == (tmp_path / "mine.hdf5", tmp_path / "mine.xmf")
        assert h5.read_bytes() == fake.trajectory and _named(xmf) == {"mine.hdf5"}
        default = cem.download_trajectory(job.id, tmp_path)
        assert default == (
            tmp_path / f"{job.id}-trajectory.h5",
            tmp_path / f"{job.id}-trajectory.xmf",
        )
        assert _named(default[1]) == {f"{job.id}-trajectory.h5"}
        alone = cem.download(job.id, "trajectory-xdmf", tmp_path / "other.xmf")
        assert _named(alone) == {"other.h5"}
        with pytest.raises(ValueError, match="another name than its sidecar"):
            cem.download_trajectory(job.id, tmp_path / "run.xmf")
    assert not list(tmp_path.glob("*.part*")) and not list(tmp_path.glob("*.tmp"))


def test_a_server_without_sidecar_gives_the_trajectory_alone(fake, tmp_path, monkeypatch):
    job = finished(fake)
    real = fake.outputs
    monkeypatch.setattr(
        fake, "outputs", lambda job_id: {k: v for k, v in real(job_id).items() if "xdmf" not in k}
    )
    with CemClient(BASE, transport=fake.transport()) as cem:
        assert cem.download_trajectory(job.id, tmp_path) == (
            tmp_path / f"{job.id}-trajectory.h5",
            None,
        )


def test_json_outputs_and_ph_curve(fake):
    job = finished(fake)
    with CemClient(BASE, transport=fake.transport()) as cem:
        curve = cem.ph_curve(job.id)
        assert curve.height.dtype == float and curve.load.tolist() == [0.0, 5.0e6, 2.0e6]
        assert curve.units == {"height": "cm", "load": "dyn/cm"}
        assert curve.peak.load == 5.0e6 and curve.peak.time == 1e-3
        assert cem.summary(job.id)["steps"] == 10
        assert cem.events(job.id) == [{"kind": "bond_break"}]
        with pytest.raises(KeyError, match="no output 'nope'"):
            cem.download(job.id, "nope")


def test_results_of_a_running_job_raise_result_not_ready(fake):
    job = fake.add_job([("running", 10)])
    with (
        CemClient(BASE, transport=fake.transport()) as cem,
        pytest.raises(cem_client.ResultNotReady),
    ):
        cem.ph_curve(job.id)
