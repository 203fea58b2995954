"""The machine line the comparison scripts print beside their figures: the CPU's model and
vector extensions (from ``lscpu``, or ``/proc/cpuinfo``), the logical CPUs and the
instruction set skillplan's kernels chose."""

from __future__ import annotations

import os
import platform
import subprocess

# The extensions that decide which kernels numpy's BLAS, scikit-learn, Pinocchio and we pick.
SIMD_FLAGS = ("sse4_2", "avx", "avx2", "fma", "avx512f", "avx512dq", "avx512bw", "avx512vl")


def cpu_model_and_flags() -> tuple[str, list[str]]:
    fields: dict[str, str] = {}
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        for line in out.splitlines():
            key, _, value = line.partition(":")
            fields[key.strip().lower()] = value.strip()
    except (OSError, subprocess.CalledProcessError):
        try:
            with open("/proc/cpuinfo") as f:
                for line in f:
                    key, _, value = line.partition(":")
                    fields.setdefault(key.strip().lower(), value.strip())
        except OSError:
            pass
    model = fields.get("model name") or platform.processor() or platform.machine()
    flags = fields.get("flags", "").split()
    return model, [f for f in SIMD_FLAGS if f in flags]


def machine_line() -> str:
    import skillplan

    model, flags = cpu_model_and_flags()
    return (
        f"CPU: {model}; {os.cpu_count()} logical CPUs; vector extensions: "
        f"{' '.join(flags) or 'none found'}; skillplan kernels: {skillplan.SIMD}"
    )
