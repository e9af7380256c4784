"""The logic of ci/slurm-test.sh: the scripts taken from docs/cluster.md, the tiny configs derived
from the project's, and the comparisons of results under Slurm with results without it.

    python3 ci/slurm/tool.py COMMAND ARGS     (exits 1 with a message on a failure or difference)

Tested by ci/slurm/test_tool.py (python3 -m unittest discover -s ci/slurm), which ci/test runs.
"""
import json, os, re, sys

def fail(msg):
    print(f"[slurm-test] {msg}", file=sys.stderr)
    sys.exit(1)

def blocks(doc):
    """The ```bash blocks of a markdown file, as text."""
    out, cur = [], None
    for line in open(doc, encoding="utf-8").read().splitlines(keepends=True):
        if cur is None and line.rstrip("\n") == "```bash":
            cur = []
        elif cur is not None and line.rstrip("\n") == "```":
            out.append("".join(cur))
            cur = None
        elif cur is not None:
            cur.append(line)
    return out

def script(doc, name):
    """The bash block whose second line is `# NAME: ...`."""
    hits = [b for b in blocks(doc) if len(b.splitlines()) > 1 and b.splitlines()[1].startswith(f"# {name}: ")]
    if len(hits) != 1:
        fail(f"{doc}: {len(hits)} ```bash blocks whose second line is '# {name}: ...' (want 1)")
    return hits[0]

def block(doc, needle):
    """The one bash block that contains NEEDLE."""
    hits = [b for b in blocks(doc) if needle in b]
    if len(hits) != 1:
        fail(f"{doc}: {len(hits)} ```bash blocks contain {needle!r} (want 1)")
    return hits[0]

def derive(src, cut, replacements, tail=""):
    """SRC (up to the line CUT, if given) with every replacement applied once, then TAIL."""
    text = open(src, encoding="utf-8").read()
    if cut:
        if cut not in text:
            fail(f"{src}: {cut!r} not found")
        text = text[: text.index(cut)]
    for a, b in replacements:
        if a not in text:
            fail(f"{src}: {a!r} not found: update ci/slurm-test.sh's tiny config")
        text = text.replace(a, b, 1)
    return text + tail

def tiny_grid(repo):
    # As xtask/tests/cli.rs a_tiny_grid_runs_resumes_and_reports.
    return derive(f"{repo}/configs/ablation.toml", None, [
        ("depths = [6, 5, 4]", "depths = [6]"),
        ("width = 128", "width = 4"),
        ('activations = ["tanh", "sigmoid"]', 'activations = ["tanh"]'),
        ("points = 256", "points = 8"),
        ("sweep_per_decade = 2", "sweep_per_decade = 1"),
        ("sweep_epochs = 200", "sweep_epochs = 2"),
    ])

def tiny_study(repo):
    # As tests/cli.rs tiny_study: a short star, a small PINN, 2 seeds, 2 conditions and a 2-point sweep.
    return derive(f"{repo}/configs/robust.toml", "# The first condition", [
        ("initial_hover_s = 2.0", "initial_hover_s = 0.5"),
        ("leg_s = 3.64", "leg_s = 2.5"),
        ("pause_s = 1.0", "pause_s = 0.2"),
        ("epochs = 10000", "epochs = 20"),
        ("points = 256", "points = 16"),
        ("hidden = [128, 128, 128, 128, 128, 128]", "hidden = [8, 8]"),
        ("seeds = 20", "seeds = 2"),
    ], '''
[[condition]]
name = "ideal"

[[condition]]
name = "indoor-ekf"
estimator = "ekf"

[[sweep]]
name = "mass"
base = "ideal"
parameter = "mass_factor"
values = [0.9, 1.1]
''')

# --- Comparisons. Wall times are the only thing allowed to differ: the `timing` objects of the
# grid's run and sweep records and of the study's PINN records, the `time_s` aggregates of the
# grid report's tables.json and its markdown tables' `time s` column. Everything else must be
# byte-identical; hidden files (temporaries of a killed writer) are counted, not compared.

def files(d):
    """{relative path: path} of the files under d, and the hidden ones (a killed writer's temporaries)."""
    out, hidden = {}, []
    for root, dirs, names in os.walk(d):
        for n in names:
            rel = os.path.relpath(os.path.join(root, n), d)
            if any(part.startswith(".") for part in rel.split(os.sep)):
                hidden.append(os.path.join(root, n))
            else:
                out[rel] = os.path.join(root, n)
    return out, hidden

def hidden_note(hidden):
    if not hidden:
        return "no hidden temporaries"
    return f"{len(hidden)} hidden temporaries left by killed writers (skipped): " + ", ".join(hidden)

def strip(v, keys):
    if isinstance(v, dict):
        return {k: strip(x, keys) for k, x in v.items() if k not in keys}
    if isinstance(v, list):
        return [strip(x, keys) for x in v]
    return v

def md_without_time(text):
    """Blanks the `time s` column of every markdown table that has one."""
    out, col, width = [], None, None
    for line in text.splitlines():
        if line.startswith("|"):
            cells = line.split("|")
            if col is None and " time s " in cells:
                col, width = cells.index(" time s "), len(cells)
            if col is not None and len(cells) == width:
                cells[col] = " - "
            line = "|".join(cells)
        else:
            col = None
        out.append(line)
    return "\n".join(out)

def html_without_time(text):
    """Blanks the `time s` column of every table of a report page (experiments::html)."""
    def table(m):
        t = m.group(0)
        heads = re.findall(r"<th>(.*?)</th>", t)
        if "time s" not in heads:
            return t
        col = heads.index("time s")
        def row(r):
            cells = re.findall(r"<td>.*?</td>", r.group(0))
            if len(cells) != len(heads):
                return r.group(0)
            cells[col] = "<td>-</td>"
            return "<tr>" + "".join(cells) + "</tr>"
        return re.sub(r"<tr>(?:<td>.*?</td>)+</tr>", row, t)
    return re.sub(r"<table.*?</table>", table, text, flags=re.S)

def grid_normalised(path, rel):
    """A grid file as compared: JSON without its wall times, markdown and the report page without
    their time column."""
    data = open(path, "rb").read()
    if rel.endswith(".json"):
        return json.dumps(strip(json.loads(data), {"timing", "time_s"}), sort_keys=True)
    if rel.endswith(".md"):
        return md_without_time(data.decode())
    if rel.endswith(".html"):
        return html_without_time(data.decode())
    return data

def study_normalised(path, rel):
    """A study file as compared: the PINN records without their `timing`, everything else as bytes."""
    data = open(path, "rb").read()
    if rel.startswith("pinns" + os.sep) and rel.endswith(".json"):
        return json.dumps(strip(json.loads(data), {"timing"}), sort_keys=True)
    return data

def compare(what, want_dir, got, normalised, skip=()):
    """got: {rel: path} (a union of directories). Every file of want_dir must be in got, equal."""
    want, _ = files(want_dir)
    want = {r: p for r, p in want.items() if not any(r.startswith(s) for s in skip)}
    got = {r: p for r, p in got.items() if not any(r.startswith(s) for s in skip)}
    bad = []
    for r in sorted(set(want) | set(got)):
        if r not in got:
            bad.append(f"missing under Slurm: {r}")
        elif r not in want:
            bad.append(f"only under Slurm: {r}")
        elif normalised(want[r], r) != normalised(got[r], r):
            bad.append(f"differs: {r} ({want[r]} vs {got[r]})")
    if bad:
        fail(f"{what}: {len(bad)} of {len(want)} files differ from the run without Slurm:\n  " + "\n  ".join(bad[:20]))
    return len(want)

def compare_grid(local, report_local, shards, report_slurm):
    """A local grid directory against the union of the shard directories (each run in one shard,
    a sweep possibly in several: every copy is compared), and the two reports."""
    union, hidden = {}, []
    want, _ = files(local)
    for s in shards:
        got, h = files(s)
        hidden += h
        for r, p in got.items():
            if r in ("shards", "report") or r.startswith("report" + os.sep):
                continue
            if r in union and r.startswith("runs" + os.sep):
                fail(f"{r} is in two shards: {union[r]} and {p}")
            if r in union and r in want:  # grid.toml, sweeps, ...: every copy must match
                if grid_normalised(p, r) != grid_normalised(want[r], r):
                    fail(f"grid: differs: {r} ({want[r]} vs {p})")
            union[r] = p
    n = compare("grid results", local, union, grid_normalised, skip=("report",))
    m = compare("grid report", report_local, files(report_slurm)[0], grid_normalised)
    print(f"{n} result files and {m} report files equal (timing aside); {hidden_note(hidden)}")

def compare_study(local, slurm):
    # invocation-*.json: the provenance of each invocation (wall time, jobs), outside the records.
    got, hidden = files(slurm)
    n = compare("study", local, got, study_normalised, skip=("invocation-",))
    print(f"{n} files equal (the PINN records' timing aside); {hidden_note(hidden)}")


def main(argv):
    cmd, args = argv[1], argv[2:]
    if cmd == "script":
        sys.stdout.write(script(*args))
    elif cmd == "block":
        sys.stdout.write(block(*args))
    elif cmd == "tiny-grid":
        sys.stdout.write(tiny_grid(*args))
    elif cmd == "tiny-study":
        sys.stdout.write(tiny_study(*args))
    elif cmd == "compare-grid":
        compare_grid(args[0], args[1], args[2:-1], args[-1])
    elif cmd == "compare-study":
        compare_study(*args)
    else:
        fail(f"unknown command {cmd}")


if __name__ == "__main__":
    main(sys.argv)
