#!/usr/bin/env python3
"""Seeded mutation fuzzing of every tcpromp loader, through the release CLI binary.

Stable toolchain, no instrumentation: each input is a shipped file (the corpus) with 1-3 seeded
mutations (bytes, lines, numbers, JSON structure), handed to the CLI subcommand that loads that
file kind. An input is a finding when the CLI

  * crashes: an exit code outside {0, 1, 2} (a Rust panic exits 101) or a signal,
  * hangs: it runs past --timeout seconds,
  * exits 2 (bad input) with other than exactly one line on stderr, or leaves a file in its
    output folder after exit 2 (a partial output that looks complete).

Findings are written to OUT/findings/<target>-<n>.<ext> beside a .txt with the command, exit code
and stderr; a JSON summary per target goes to OUT/summary.json. Same --seed, same inputs.

Targets (file kind: subcommands that load it):
  demo-csv     demonstration CSV t,x,y,z,qw,qx,qy,qz: generalize --demo, ik-path --poses
  joint-csv    joint-trajectory CSV t,q1..q7: check --trajectory, encode --trajectories
  scene-toml   scene TOML: scene, check --scene
  urdf         URDF: fk --robot
  promp-json   ProMP JSON: sample --promp, constraints --promp
  problem-json task-space problem JSON: optimize --problem
  plan-json    adaptation plan JSON: adapt --plan

Usage: scripts/fuzz/fuzz_loaders.py [--bin target/release/tcpromp] [--targets all|a,b]
       [--seconds-per-target 600] [--inputs-per-target N] [--seed 1] [--out /tmp/tcpromp-fuzz] [--jobs 1]
Exit code: 0 no finding, 1 findings (listed), 2 bad usage or a missing corpus.
"""

import argparse
import concurrent.futures
import hashlib
import json
import os
import random
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
SCENE = os.path.join(REPO, "scenes", "single_obstacle.toml")
JOINTS = os.path.join(REPO, "scenes", "single_obstacle_above_joints.csv")

# A small serial URDF, used as corpus when the shared reference URDFs are absent (a clean clone).
FALLBACK_URDF = """<?xml version="1.0"?>
<robot name="two_link">
  <link name="base"/>
  <link name="l1"/>
  <link name="l2"/>
  <link name="tcp"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.1" upper="3.1" effort="10" velocity="1"/>
  </joint>
  <joint name="j2" type="revolute">
    <parent link="l1"/><child link="l2"/>
    <origin xyz="0.3 0 0" rpy="1.5708 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="10" velocity="1"/>
  </joint>
  <joint name="tool" type="fixed">
    <parent link="l2"/><child link="tcp"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/>
  </joint>
</robot>
"""

INTERESTING = [
    "0", "-0", "-0.0", "1", "-1", "1e308", "-1e308", "1.7976931348623157e308", "1e-308",
    "5e-324", "1e400", "-1e400", "NaN", "nan", "inf", "-inf", "Infinity", "1e16", "1e-16",
    "18446744073709551616", "9223372036854775807", "-9223372036854775808", "4294967296",
    "1e6", "0.5", "3.15", "100", "", "1.0.0", "0x10", "true", "null", "\"\"",
]

NUMBER = re.compile(rb"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


class Target:
    """A file kind: its corpus and the CLI invocations that load it."""

    def __init__(self, name, ext, corpus, commands):
        self.name = name
        self.ext = ext
        self.corpus = corpus  # list of bytes
        self.commands = commands  # list of fn(input_path, out_dir) -> argv tail


def read(path):
    with open(path, "rb") as f:
        return f.read()


def build_targets(binary, work):
    """The seven targets; derived corpus files (a ProMP, a plan) are made once with the CLI."""
    t = {}
    demos = sorted(os.path.join(REPO, "data", "demos", f) for f in os.listdir(os.path.join(REPO, "data", "demos")) if f.endswith(".csv"))
    tool = os.path.join(REPO, "scenes", "single_obstacle_above_tool.csv")
    t["demo-csv"] = Target(
        "demo-csv", "csv", [read(p) for p in demos + [tool]],
        [
            lambda i, o: ["generalize", "--demo", i, "--start", "0.3,0.2,0.2", "--end", "0.3,-0.2,0.2",
                          "--steps", "20", "--out", os.path.join(o, "g.csv")],
            lambda i, o: ["ik-path", "--poses", i, "--restarts", "1", "--out", os.path.join(o, "j.csv")],
        ],
    )
    t["joint-csv"] = Target(
        "joint-csv", "csv", [read(JOINTS)],
        [
            lambda i, o: ["check", "--scene", SCENE, "--trajectory", i],
            lambda i, o: ["encode", "--trajectories", i, "--n-basis", "8", "--quiet", "--out",
                          os.path.join(o, "p.json")],
        ],
    )
    scenes = sorted(os.path.join(REPO, "scenes", f) for f in os.listdir(os.path.join(REPO, "scenes")) if f.endswith(".toml"))
    t["scene-toml"] = Target(
        "scene-toml", "toml", [read(p) for p in scenes],
        [
            lambda i, o: ["scene", i],
            lambda i, o: ["check", "--scene", i, "--trajectory", JOINTS],
        ],
    )
    shared = os.environ.get("TCPROMP_SHARED", os.path.join(REPO, "..", "shared"))
    urdfs = [os.path.join(shared, "reference", f) for f in ("xarm7.urdf", "xarm7_gripper.urdf")]
    urdfs = [p for p in urdfs if os.path.exists(p)]
    t["urdf"] = Target(
        "urdf", "urdf", [read(p) for p in urdfs] + [FALLBACK_URDF.encode()],
        [
            lambda i, o: ["fk", "--robot", i, "--q", "0.1,-0.2,0.1,0.3,0,0.2,0"],
            lambda i, o: ["fk", "--robot", i, "--q", "0.1,0.2"],
        ],
    )
    promp = os.path.join(work, "corpus_promp.json")
    run_ok(binary, ["encode", "--trajectories", JOINTS, "--n-basis", "8", "--quiet", "--out", promp])
    t["promp-json"] = Target(
        "promp-json", "json", [read(promp)],
        [
            lambda i, o: ["sample", "--promp", i, "--n", "2", "--steps", "20", "--out", o],
            lambda i, o: ["constraints", "--promp", i, "--scene", SCENE, "--monte-carlo", "200", "--quiet"],
        ],
    )
    problems = sorted(os.path.join(REPO, "problems", f) for f in os.listdir(os.path.join(REPO, "problems")) if f.endswith(".json"))
    t["problem-json"] = Target(
        "problem-json", "json", [read(p) for p in problems],
        [lambda i, o: ["optimize", "--problem", i, "--samples", "10000", "--out", os.path.join(o, "o.json")]],
    )
    plan_dir = os.path.join(work, "corpus_plan")
    run_ok(binary, ["adapt", "--scene", SCENE, "--grid", "2", "--out", plan_dir])
    t["plan-json"] = Target(
        "plan-json", "json", [read(os.path.join(plan_dir, "plan.json"))],
        [lambda i, o: ["adapt", "--scene", SCENE, "--plan", i, "--grid", "2", "--out", o]],
    )
    return t


def run_ok(binary, args):
    r = subprocess.run([binary] + args, capture_output=True, timeout=600)
    if r.returncode != 0:
        sys.stderr.write(f"corpus step failed ({r.returncode}): {' '.join(args)}\n{r.stderr.decode(errors='replace')}")
        sys.exit(2)


# ---- mutations -------------------------------------------------------------------------------

def mutate_bytes(rng, data, corpus):
    data = bytearray(data)
    op = rng.randrange(6)
    if not data:
        return bytes(rng.randrange(256) for _ in range(rng.randrange(1, 16)))
    i = rng.randrange(len(data))
    if op == 0:
        data[i] ^= 1 << rng.randrange(8)
    elif op == 1:
        data[i] = rng.choice(b"\x00\xff,;\n\r\"'[]{}<>=.-+eE0123456789 \t#")
    elif op == 2:
        data[i:i] = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 8)))
    elif op == 3:
        del data[i:i + rng.randrange(1, 64)]
    elif op == 4:
        j = min(len(data), i + rng.randrange(1, 64))
        data[i:i] = data[i:j]
    else:
        del data[i:]
    return bytes(data)


def mutate_lines(rng, data, corpus):
    lines = data.split(b"\n")
    op = rng.randrange(5)
    i = rng.randrange(len(lines))
    if op == 0:
        del lines[i]
    elif op == 1:
        lines.insert(i, lines[rng.randrange(len(lines))])
    elif op == 2:
        j = rng.randrange(len(lines))
        lines[i], lines[j] = lines[j], lines[i]
    elif op == 3:
        other = rng.choice(corpus).split(b"\n")
        lines[i:i] = other[rng.randrange(len(other)):][: rng.randrange(1, 10)]
    else:
        fields = lines[i].split(b",")
        k = rng.randrange(len(fields))
        if rng.random() < 0.5:
            del fields[k]
        else:
            fields.insert(k, fields[rng.randrange(len(fields))])
        lines[i] = b",".join(fields)
    return b"\n".join(lines)


def mutate_number(rng, data, corpus):
    spans = [m.span() for m in NUMBER.finditer(data)]
    if not spans:
        return mutate_bytes(rng, data, corpus)
    a, b = rng.choice(spans)
    old = data[a:b]
    r = rng.random()
    if r < 0.6:
        new = rng.choice(INTERESTING).encode()
    else:
        try:
            v = float(old)
        except ValueError:
            v = 1.0
        v *= rng.choice([-1.0, 10.0, 0.1, 1e6, 1e-6, 1e150, 1e-150, 2.0, 0.0])
        new = repr(v).encode()
    return data[:a] + new + data[b:]


def json_leaves(node, path=()):
    if isinstance(node, dict):
        yield path, node
        for k, v in node.items():
            yield from json_leaves(v, path + (k,))
    elif isinstance(node, list):
        yield path, node
        for k, v in enumerate(node):
            yield from json_leaves(v, path + (k,))
    else:
        yield path, node


def mutate_json(rng, data, corpus):
    try:
        doc = json.loads(data)
    except (ValueError, UnicodeDecodeError):
        return mutate_number(rng, data, corpus)
    nodes = list(json_leaves(doc))
    path, node = rng.choice(nodes)
    replacement = rng.choice([
        None, "", "x", 0, -1, 1e308, -1e308, 5e-324, 10**20, True, [], {}, [0], [[0]],
        float("nan"), float("inf"),
    ])
    op = rng.randrange(4)
    if op == 0 and path:
        parent = doc
        for k in path[:-1]:
            parent = parent[k]
        if isinstance(parent, list):
            del parent[path[-1]]
        else:
            del parent[path[-1]]
    elif op == 1 and isinstance(node, list) and node:
        node.append(node[rng.randrange(len(node))])
    elif path:
        parent = doc
        for k in path[:-1]:
            parent = parent[k]
        parent[path[-1]] = replacement
    else:
        doc = replacement
    # allow_nan: json.dumps writes NaN/Infinity, which strict JSON readers must refuse.
    return json.dumps(doc).encode()


def mutate(rng, target, data):
    ops = [mutate_bytes, mutate_lines, mutate_number, mutate_number]
    if target.ext == "json":
        ops += [mutate_json, mutate_json, mutate_json]
    for _ in range(rng.choice([1, 1, 2, 3])):
        data = rng.choice(ops)(rng, data, target.corpus)
    return data


# ---- running ---------------------------------------------------------------------------------

class Stats:
    def __init__(self, name):
        self.name = name
        self.inputs = 0
        self.exits = {}
        self.crashes = 0
        self.hangs = 0
        self.multi_line = 0
        self.leftovers = 0
        self.signatures = {}
        self.seconds = 0.0
        self.lock = threading.Lock()

    def to_json(self):
        return {
            "target": self.name, "inputs": self.inputs, "seconds": round(self.seconds, 1),
            "exit_codes": {str(k): v for k, v in sorted(self.exits.items(), key=lambda kv: str(kv[0]))},
            "crashes": self.crashes, "hangs": self.hangs,
            "exit2_not_one_line": self.multi_line, "exit2_left_output": self.leftovers,
            "finding_signatures": self.signatures,
        }


def signature(stderr):
    """The panic location, or the last stderr line with numbers and paths folded (one entry per
    kind of message, not per value)."""
    m = re.search(r"panicked at ([^\n]+)", stderr)
    if m:
        return "panic at " + m.group(1).strip().rstrip(":")
    if not stderr.strip():
        return "(no stderr)"
    last = stderr.strip().splitlines()[-1]
    last = re.sub(r"/\S*/input\.\w+", "INPUT", last)
    last = re.sub(r"-?\d+(\.\d+)?([eE][-+]?\d+)?", "N", last)
    return last[:160]


def run_one(binary, target, data, n, findings_dir, timeout, stats, work):
    with tempfile.TemporaryDirectory(dir=work) as d:
        inp = os.path.join(d, "input." + target.ext)
        with open(inp, "wb") as f:
            f.write(data)
        out = os.path.join(d, "out")
        os.mkdir(out)
        argv = [binary] + target.commands[n % len(target.commands)](inp, out)
        kind = None
        try:
            r = subprocess.run(argv, capture_output=True, timeout=timeout, cwd=d)
            code = r.returncode
            stderr = r.stderr.decode(errors="replace")
        except subprocess.TimeoutExpired as e:
            code = "timeout"
            stderr = (e.stderr or b"").decode(errors="replace")
            kind = "hang"
        if kind is None:
            if code not in (0, 1, 2):
                kind = "crash"
            elif code == 2:
                lines = [l for l in stderr.splitlines() if l.strip()]
                if len(lines) != 1:
                    kind = "exit2_not_one_line"
                elif os.listdir(out):
                    kind = "exit2_left_output"
        with stats.lock:
            stats.inputs += 1
            stats.exits[code] = stats.exits.get(code, 0) + 1
            if kind is None:
                return
            if kind == "crash":
                stats.crashes += 1
            elif kind == "hang":
                stats.hangs += 1
            elif kind == "exit2_not_one_line":
                stats.multi_line += 1
            else:
                stats.leftovers += 1
            sig = f"{kind}: {signature(stderr)}"
            first = sig not in stats.signatures
            stats.signatures[sig] = stats.signatures.get(sig, 0) + 1
        if first:
            h = hashlib.sha1(data).hexdigest()[:10]
            base = os.path.join(findings_dir, f"{target.name}-{h}")
            with open(base + "." + target.ext, "wb") as f:
                f.write(data)
            with open(base + ".txt", "w") as f:
                f.write(f"{kind}\nexit {code}\n{' '.join(argv[1:])}\n\n{stderr}")


def fuzz_target(binary, target, seconds, max_inputs, seed, jobs, findings_dir, timeout, work):
    stats = Stats(target.name)
    rng = random.Random(f"{seed}:{target.name}")
    start = time.monotonic()
    n = 0
    with concurrent.futures.ThreadPoolExecutor(max_workers=jobs) as pool:
        pending = set()
        while time.monotonic() - start < seconds and (max_inputs is None or n < max_inputs):
            while len(pending) < 2 * jobs and (max_inputs is None or n < max_inputs):
                data = mutate(rng, target, rng.choice(target.corpus))
                pending.add(pool.submit(run_one, binary, target, data, n, findings_dir, timeout, stats, work))
                n += 1
            done, pending = concurrent.futures.wait(pending, return_when=concurrent.futures.FIRST_COMPLETED)
            for f in done:
                f.result()
        for f in pending:
            f.result()
    stats.seconds = time.monotonic() - start
    return stats


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bin", default=os.path.join(REPO, "target", "release", "tcpromp"))
    ap.add_argument("--targets", default="all")
    ap.add_argument("--seconds-per-target", type=float, default=600.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--inputs-per-target", type=int, default=None,
                    help="stop a target after this many inputs (the same inputs on every machine)")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--timeout", type=float, default=30.0, help="seconds before an input counts as a hang")
    ap.add_argument("--out", default=os.path.join(tempfile.gettempdir(), "tcpromp-fuzz"))
    a = ap.parse_args()
    a.bin = os.path.abspath(a.bin)  # inputs run with their temporary folder as working directory
    if not os.access(a.bin, os.X_OK):
        sys.stderr.write(f"no executable CLI at {a.bin}: build it with `cargo build --release -p tcpromp-cli`\n")
        return 2
    os.makedirs(a.out, exist_ok=True)
    findings_dir = os.path.join(a.out, "findings")
    os.makedirs(findings_dir, exist_ok=True)
    work = tempfile.mkdtemp(prefix="work-", dir=a.out)
    try:
        targets = build_targets(a.bin, work)
        names = list(targets) if a.targets == "all" else a.targets.split(",")
        unknown = [n for n in names if n not in targets]
        if unknown:
            sys.stderr.write(f"unknown target(s) {unknown}; known: {', '.join(targets)}\n")
            return 2
        summary = []
        for name in names:
            s = fuzz_target(a.bin, targets[name], a.seconds_per_target, a.inputs_per_target, a.seed, a.jobs, findings_dir, a.timeout, work)
            summary.append(s.to_json())
            print(json.dumps(s.to_json()), flush=True)
        with open(os.path.join(a.out, "summary.json"), "w") as f:
            json.dump({"seed": a.seed, "seconds_per_target": a.seconds_per_target, "targets": summary}, f, indent=1)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    found = sum(t["crashes"] + t["hangs"] + t["exit2_not_one_line"] + t["exit2_left_output"] for t in summary)
    if found:
        print(f"{found} finding(s); inputs in {findings_dir}")
        return 1
    print("no findings")
    return 0


if __name__ == "__main__":
    sys.exit(main())
