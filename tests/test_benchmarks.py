"""What a benchmark JSON records of the machine it ran on."""

from __future__ import annotations

from pathlib import Path

from pathsc_apps.experiments.timing import cpu_facts, machine_facts

# Two processors of an AVX2-only core, as /proc/cpuinfo lists them (trimmed).
ZEN2 = """processor\t: 0
vendor_id\t: AuthenticAMD
cpu family\t: 23
model\t\t: 49
model name\t: AMD EPYC 7B12
flags\t\t: fpu sse2 avx fma avx2 sha_ni

processor\t: 1
vendor_id\t: AuthenticAMD
cpu family\t: 23
model\t\t: 49
model name\t: AMD EPYC 7B12
flags\t\t: fpu sse2 avx fma avx2 sha_ni avx512f
"""

SAPPHIRE_RAPIDS_FLAGS = "fpu avx fma avx2 avx512f avx512_vnni avx512_bf16 amx_bf16 amx_tile"


def test_cpu_facts_read_the_first_processor_and_only_the_listed_simd_flags() -> None:
    facts = cpu_facts(ZEN2)
    # The second block's avx512f must not leak in: only the first processor is read.
    assert facts == {
        "cpu": "AMD EPYC 7B12",
        "cpu_family": "23",
        "cpu_model": "49",
        "simd": ["avx2", "fma"],
    }
    wide = cpu_facts(f"model name\t: Intel Xeon\nflags\t\t: {SAPPHIRE_RAPIDS_FLAGS}\n")
    assert wide["simd"] == [
        "avx2",
        "fma",
        "avx512f",
        "avx512_bf16",
        "avx512_vnni",
        "amx_bf16",
        "amx_tile",
    ]
    assert wide["cpu_family"] is None


def test_machine_facts_without_a_cpuinfo_file_say_so_instead_of_failing(tmp_path: Path) -> None:
    facts = machine_facts(str(tmp_path / "missing"))
    assert facts["cpu"] is None and facts["simd"] is None
    assert facts["logical_cpus"] >= 1
    present = machine_facts(str(_write(tmp_path / "cpuinfo", ZEN2)))
    assert present["cpu"] == "AMD EPYC 7B12" and present["simd"] == ["avx2", "fma"]


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path
