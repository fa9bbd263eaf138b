"""Studies scale out on multi-controller JAX: `jaxpen.model.map_replicas` over two
local processes (`jax.distributed`, CPU collectives) returns exactly what one
process returns (slow tier)."""

import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import Job, job_dir

import jaxpen

ROOT = Path(__file__).resolve().parent.parent
N = 7  # replicas: not a multiple of the processes, so the gather pads


def replica(i):
    """A prediction sweep seeded by i: 16 random drops' depths [m]."""
    rng = np.random.default_rng(i)
    h = rng.uniform(0.01, 0.5, 16)
    omega = rng.uniform(0.0, 10.0, 16)
    return jaxpen.penetration_depth(0.02, 8000.0, 2500.0, 0.6, h, omega, Kv=0.4, Kz0=8.0, C=0.05)


WORKER = """
import sys
import jax
import numpy as np
port, pid, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
jax.distributed.initialize(coordinator_address=f"127.0.0.1:{port}", num_processes=2, process_id=pid)
import jaxpen
sys.path.insert(0, "tests")
from test_distributed import N, replica
np.save(out, jaxpen.model.map_replicas(replica, N))
jax.distributed.shutdown()
"""


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def two_processes():
    folder = job_dir("distributed")
    port = str(free_port())
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    procs = [subprocess.Popen([sys.executable, "-c", WORKER, port, str(p), os.path.join(folder, f"{p}.npy")],
                              cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for p in range(2)]
    logs = [p.communicate(timeout=300)[0] for p in procs]
    return [p.returncode for p in procs], logs, [os.path.join(folder, f"{p}.npy") for p in range(2)]


JOB = Job(two_processes)


@pytest.mark.slow
def test_two_processes_give_what_one_gives():
    codes, logs, paths = JOB.result()
    assert codes == [0, 0], logs
    one = jaxpen.model.map_replicas(replica, N)
    assert one.shape == (N, 16)
    for path in paths:  # every process holds the whole result, in order
        assert np.array_equal(np.load(path), one)
