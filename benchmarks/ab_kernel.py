"""Paired A/B timing of two versions of the C++ kernel in one process (never a CI gate).

    python benchmarks/ab_kernel.py [--old REV] [--new REV] [--rounds 1500] [--batch 10] [--march native]

On a shared machine the speed of the core changes from second to second, so two
builds timed one after the other differ by more than a 5 % change in the code
(the reason the kernel-speed section quotes runs in alternating pairs). This
script compiles both versions of cpp/ into one program, each in its own
namespace, and times them on the same images in rounds of old, new, old, each
a batch of calls of one version whose median is kept; it prints each version's
min and median (of those batch medians) and the median of the per-round ratios
new / (mean of the two olds), which the load of the moment cancels out of.

--batch: calls of one version in a row (default 10). Within a batch the version's
data (about 2 MB at 320x240) stays in the L2 cache from call to call, as in a servo
loop; with --batch 1 every call follows one of the other version and finds its
data evicted, which measured ~3 % slower and penalises data-hungry changes
(with --batch 1, the cache effects of both versions are mixed in).

--old: a git revision (default HEAD); --new: a revision, or the working tree
(default). --march: what both versions are compiled for (g++ -march; default native,
x86-64-v3 to time the avx2 path's code on an AVX-512 CPU, x86-64 the portable one's).
Needs g++ and the Eigen headers (the system's, or the cmeel-eigen
wheel that the build uses); the images come from the installed mivs (the same
320x240 scene as bench_kernel.py).

--keep DIR: build in DIR and keep it; the script then prints the program's command
line, to profile it with timer sampling (hardware counters are not available on this
virtual machine): `perf record -e cpu-clock <command>`, then `perf report --sort symbol`
(the old version's symbols are in mivs_a, the new one's in mivs_b).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import mivs
from mivs.sim import PlanarScene, fronto_parallel_pose
from mivs.textures import load_texture

ROOT = Path(__file__).resolve().parents[1]
FLAGS = ["-O3", "-DNDEBUG", "-std=c++17", "-mprefer-vector-width=512"]  # and -march=(--march)

WRAP = r"""
#include <cmath>
#include <optional>
#include "mivs/mutual_information.hpp"
#define CAT2(a, b) a##b
#define CAT(a, b) CAT2(a, b)
extern "C" void* CAT(PREFIX, make)(const double* ref, int h, int w, double f) {
  const mivs::RowMatrixXd r = Eigen::Map<const mivs::RowMatrixXd>(ref, h, w);
  return new mivs::MIKernel(r, std::nullopt, mivs::Intrinsics{f, f, (w - 1) / 2.0, (h - 1) / 2.0}, 1.0, 8, 2);
}
extern "C" double CAT(PREFIX, run)(void* k, const double* img, int h, int w, int what) {
  const Eigen::Map<const mivs::RowMatrixXd> m(img, h, w);
  const auto* kernel = static_cast<mivs::MIKernel*>(k);
  if (what == 0) return kernel->value(m);
  return kernel->derivatives(m, what == 1 ? mivs::HessianKind::kNone : mivs::HessianKind::kFull).gradient[0];
}
"""

MAIN = r"""
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <fstream>
#include <vector>
extern "C" {
void* a_make(const double*, int, int, double); double a_run(void*, const double*, int, int, int);
void* b_make(const double*, int, int, double); double b_run(void*, const double*, int, int, int);
}
static double now() { timespec ts; clock_gettime(CLOCK_MONOTONIC, &ts); return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6; }
int main(int argc, char** argv) {
  const int h = std::atoi(argv[1]), w = std::atoi(argv[2]), rounds = std::atoi(argv[5]), batch = std::atoi(argv[7]);
  const double f = std::atof(argv[6]);
  std::vector<double> ref(h * w), img(h * w);
  std::ifstream(argv[3], std::ios::binary).read(reinterpret_cast<char*>(ref.data()), h * w * 8);
  std::ifstream(argv[4], std::ios::binary).read(reinterpret_cast<char*>(img.data()), h * w * 8);
  void* a = a_make(ref.data(), h, w, f);
  void* b = b_make(ref.data(), h, w, f);
  const char* names[] = {"MI value", "MI + gradient", "MI + gradient + full Hessian"};
  for (int what = 0; what < 3; ++what) {
    const int n = std::max(1, (what == 2 ? rounds / 4 + 1 : rounds) / batch);
    const double va = a_run(a, img.data(), h, w, what), vb = b_run(b, img.data(), h, w, what);
    std::vector<double> ta, tb, ratio;
    // one round: `batch` calls of old, of new, of old, each batch's median kept
    auto median_of_batch = [&](auto run) {
      std::vector<double> t(batch);
      for (double& ti : t) {
        const double t0 = now();
        run();
        ti = now() - t0;
      }
      std::sort(t.begin(), t.end());
      return t[batch / 2];
    };
    for (int i = 0; i < n; ++i) {
      const double a0 = median_of_batch([&] { a_run(a, img.data(), h, w, what); });
      const double b0 = median_of_batch([&] { b_run(b, img.data(), h, w, what); });
      const double a1 = median_of_batch([&] { a_run(a, img.data(), h, w, what); });
      ta.push_back(0.5 * (a0 + a1));
      tb.push_back(b0);
      ratio.push_back(tb.back() / ta.back());
    }
    std::sort(ta.begin(), ta.end()); std::sort(tb.begin(), tb.end()); std::sort(ratio.begin(), ratio.end());
    std::printf("| %s | %.3f | %.3f | %.3f | %.3f | %.3f | %.3f | %.2g |\n", names[what], ta[0], ta[n / 2], tb[0],
                tb[n / 2], ratio[n / 4], ratio[n / 2], vb - va);
  }
}
"""


def export_cpp(rev: str | None, dest: Path) -> None:
    """cpp/ of a git revision, or of the working tree when rev is None, into dest/cpp."""
    if rev is None:
        shutil.copytree(ROOT / "cpp", dest / "cpp")
        return
    dest.mkdir(parents=True, exist_ok=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "cpp"], capture_output=True)
    if archive.returncode != 0:
        raise ValueError(f"{rev!r} is not a revision of this repository with a cpp/ folder")
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive.stdout, check=True)


def eigen_include() -> str:
    if Path("/usr/include/eigen3/Eigen").is_dir():
        return "/usr/include/eigen3"
    prefix = subprocess.run([sys.executable, "-m", "cmeel", "cmake"], check=True, capture_output=True, text=True)
    return str(Path(prefix.stdout.strip()) / "include" / "eigen3")


def build(work: Path, trees: dict[str, Path], march: str = "native") -> Path:
    flags = [*FLAGS, f"-march={march}"]
    (work / "wrap.cpp").write_text(WRAP)
    (work / "main.cpp").write_text(MAIN)
    eigen = eigen_include()
    jobs = []
    for tag, tree in trees.items():  # each version in its own namespace: -Dmivs=mivs_a, mivs_b
        sources = sorted((tree / "cpp" / "src").glob("*.cpp")) + [work / "wrap.cpp"]
        for src in sources:
            obj = work / f"{tag}_{src.stem}.o"
            jobs.append((["g++", *flags, f"-Dmivs=mivs_{tag}", f"-DPREFIX={tag}_", f"-I{tree / 'cpp' / 'include'}",
                          f"-I{eigen}", "-c", str(src), "-o", str(obj)], obj))
    with ThreadPoolExecutor() as pool:
        for result in pool.map(lambda job: subprocess.run(job[0], capture_output=True, text=True), jobs):
            if result.returncode != 0:
                sys.exit(f"ab_kernel: compilation failed:\n{result.stderr[-2000:]}")
    exe = work / "ab"
    subprocess.run(["g++", *flags, str(work / "main.cpp"), *[str(obj) for _, obj in jobs], "-o", str(exe)], check=True)
    return exe


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", default="HEAD", help="git revision (default HEAD)")
    ap.add_argument("--new", default=None, help="git revision (default: the working tree)")
    ap.add_argument("--rounds", type=int, default=1500, help="calls of each version (default 1500)")
    ap.add_argument("--batch", type=int, default=10,
                    help="calls of one version in a row, their median kept (default 10; 1: every call follows "
                         "one of the other version, whose data has left the cache)")
    ap.add_argument("--march", default="native",
                    help="g++ -march of both versions (default native; x86-64-v3: the avx2 path's, x86-64-v4: the "
                         "avx512 path's, x86-64: the portable one's)")
    ap.add_argument("--keep", type=Path, default=None, help="build in this (new or empty) folder and keep it")
    args = ap.parse_args(argv)
    if args.rounds < 10:
        ap.error("--rounds: at least 10")
    if args.batch < 1:
        ap.error("--batch: at least 1")

    camera = mivs.CameraIntrinsics.from_fovy(60.0, 320, 240)
    scene = PlanarScene(load_texture("camera"), 2.4, camera)
    w_T_cd = fronto_parallel_pose(1.0)
    ref = mivs.prefilter(scene.render(w_T_cd))
    img = mivs.prefilter(scene.render(mivs.pose_from_offset(w_T_cd, [0.03, -0.02, 0.02, 2.0, -1.0, 3.0])))
    if args.keep is not None and args.keep.exists() and any(args.keep.iterdir()):
        ap.error(f"--keep: {args.keep} is not empty")
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp) if args.keep is None else args.keep
        work.mkdir(parents=True, exist_ok=True)
        for flag, rev, dest in (("--old", args.old, "old"), ("--new", args.new, "new")):
            try:
                export_cpp(rev, work / dest)
            except ValueError as err:
                ap.error(f"{flag}: {err}")
        exe = build(work, {"a": work / "old", "b": work / "new"}, args.march)
        ref.tofile(work / "ref.bin")
        img.tofile(work / "img.bin")
        print(f"old: {args.old}   new: {args.new or 'working tree'}   -march={args.march}   "
              f"calls: {args.rounds} of each (rounds of old, new, old in batches of {args.batch})")
        print("| work | old min ms | old median | new min | new median | new/old q25 | new/old median | new - old |")
        print("|---|---|---|---|---|---|---|---|")
        sys.stdout.flush()
        command = [str(exe), "240", "320", str(work / "ref.bin"), str(work / "img.bin"), str(args.rounds),
                   repr(camera.px), str(args.batch)]
        subprocess.run(command, check=True)
        if args.keep is not None:
            print("kept; the program: " + " ".join(command))


if __name__ == "__main__":
    main()
