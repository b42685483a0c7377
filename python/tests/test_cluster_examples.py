"""The Kubernetes example job, validated offline against Kubernetes' own OpenAPI schemas
(`kubernetes-validate`, strict: unknown fields fail). No local cluster can be had on
this machine (kind, k3s and minikube fetch images or binaries from outside the package
registries), so this dry-run is what checks it; the SLURM example runs for real
(tests/slurm/run.sh)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
JOB = ROOT / "docs" / "k8s_indexed_job.yaml"


def validate(path: Path) -> subprocess.CompletedProcess:
    exe = shutil.which("kubernetes-validate") or str(Path(sys.executable).parent / "kubernetes-validate")
    return subprocess.run([exe, "--strict", "-k", "1.30.0", str(path)], capture_output=True, text=True)


def test_the_indexed_job_passes_strict_validation():
    r = validate(JOB)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "passed" in r.stdout + r.stderr


def test_the_validation_catches_a_mistyped_field(tmp_path):
    broken = tmp_path / "job.yaml"
    broken.write_text(JOB.read_text().replace("completionMode:", "completionMod:"))
    r = validate(broken)
    assert r.returncode != 0
