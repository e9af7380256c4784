"""Tests of ci/slurm/tool.py: the extraction from the docs, the tiny configs and the comparisons.

    python3 -m unittest discover -s ci/slurm      (stdlib only; ci/test runs it)
"""
import contextlib
import io
import json
import os
import pathlib
import sys
import tempfile
import tomllib
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import tool  # noqa: E402

REPO = pathlib.Path(__file__).resolve().parents[2]


def failing(test, fn, *args):
    """Calls fn(*args), which must fail (tool.fail: exit 1); returns its message."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), test.assertRaises(SystemExit) as e:
        fn(*args)
    test.assertEqual(e.exception.code, 1)
    return err.getvalue()


def write(root, files):
    for rel, text in files.items():
        p = pathlib.Path(root, rel)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)


DOC = """# A page

```bash
#!/bin/bash
# ablate.sbatch: the grid
echo ablate
```

```toml
# not bash
```

```bash
sbatch --array=1-3 ablate.sbatch --grid tiny.toml
```

```bash
#!/bin/bash
# report.sbatch: the report
echo report
```
"""


class Extraction(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.TemporaryDirectory()
        self.doc = os.path.join(self.dir.name, "page.md")
        write(self.dir.name, {"page.md": DOC})

    def tearDown(self):
        self.dir.cleanup()

    def test_blocks_are_the_bash_fences_only(self):
        blocks = tool.blocks(self.doc)
        self.assertEqual(len(blocks), 3)
        self.assertTrue(all("not bash" not in b for b in blocks))
        self.assertEqual(blocks[0], "#!/bin/bash\n# ablate.sbatch: the grid\necho ablate\n")

    def test_a_script_is_found_by_its_second_line_and_must_be_unique(self):
        self.assertIn("echo report", tool.script(self.doc, "report.sbatch"))
        self.assertIn("0 ```bash blocks", failing(self, tool.script, self.doc, "robust.sbatch"))
        write(self.dir.name, {"page.md": DOC + DOC})
        self.assertIn("2 ```bash blocks", failing(self, tool.script, self.doc, "ablate.sbatch"))

    def test_a_block_is_found_by_what_it_contains_and_must_be_unique(self):
        self.assertTrue(tool.block(self.doc, "--grid tiny.toml").startswith("sbatch --array=1-3"))
        self.assertIn("2 ```bash blocks", failing(self, tool.block, self.doc, "#!/bin/bash"))


class TinyConfigs(unittest.TestCase):
    def test_derive_cuts_replaces_once_and_names_what_is_missing(self):
        with tempfile.TemporaryDirectory() as d:
            write(d, {"c.toml": "a = 1\na = 1\n# cut here\nb = 2\n"})
            src = os.path.join(d, "c.toml")
            self.assertEqual(tool.derive(src, "# cut", [("a = 1", "a = 3")], "t\n"), "a = 3\na = 1\nt\n")
            self.assertIn("'z = 9' not found", failing(self, tool.derive, src, None, [("z = 9", "")]))
            self.assertIn("not found", failing(self, tool.derive, src, "# absent", []))

    def test_the_tiny_grid_and_study_are_the_project_configs_shrunk(self):
        grid = tomllib.loads(tool.tiny_grid(REPO))
        self.assertEqual(
            (grid["grid"]["depths"], grid["grid"]["width"], grid["grid"]["activations"]), ([6], 4, ["tanh"])
        )
        self.assertEqual((grid["run"]["points"], grid["run"]["sweep_epochs"]), (8, 2))
        study = tomllib.loads(tool.tiny_study(REPO))
        self.assertEqual([c["name"] for c in study["condition"]], ["ideal", "indoor-ekf"])
        self.assertEqual(study["sweep"][0]["values"], [0.9, 1.1])
        self.assertEqual((study["run"]["hidden"], study["study"]["seeds"]), ([8, 8], 2))


class Normalisation(unittest.TestCase):
    def test_markdown_loses_its_time_column_only(self):
        md = "| model | time s | x |\n| --- | --- | --- |\n| PID | 1.5 | 0.2 |\n\n| a | b |\n| 1 | 2 |"
        self.assertEqual(
            tool.md_without_time(md),
            "| model | - | x |\n| --- | - | --- |\n| PID | - | 0.2 |\n\n| a | b |\n| 1 | 2 |",
        )

    def test_the_report_page_loses_its_time_column_only(self):
        page = ('<table class="sortable">\n<thead><tr><th>model</th><th>time s</th><th>x</th></tr></thead>\n'
                "<tbody>\n<tr><td>PID</td><td>1.5</td><td>0.2</td></tr>\n</tbody>\n</table>\n"
                "<table><thead><tr><th>a</th></tr></thead>\n<tbody>\n<tr><td>7</td></tr>\n</tbody>\n</table>")
        got = tool.html_without_time(page)
        self.assertIn("<tr><td>PID</td><td>-</td><td>0.2</td></tr>", got)
        self.assertIn("<tr><td>7</td></tr>", got)
        self.assertEqual(tool.html_without_time(page.replace("1.5", "9.9")), got)

    def test_json_loses_its_wall_times_at_any_depth(self):
        with tempfile.TemporaryDirectory() as d:
            a = {"row": {"timing": {"train_s": 1}, "mae": 0.5}, "time_s": [1, 2], "k": [{"timing": 3, "v": 1}]}
            b = {"row": {"timing": {"train_s": 9}, "mae": 0.5}, "time_s": [7], "k": [{"timing": 4, "v": 1}]}
            write(d, {"a.json": json.dumps(a), "b.json": json.dumps(b)})
            na = tool.grid_normalised(os.path.join(d, "a.json"), "a.json")
            self.assertEqual(na, tool.grid_normalised(os.path.join(d, "b.json"), "b.json"))
            b["row"]["mae"] = 0.6
            write(d, {"b.json": json.dumps(b)})
            self.assertNotEqual(na, tool.grid_normalised(os.path.join(d, "b.json"), "b.json"))


class Comparisons(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.root = self.tmp.name

    def tearDown(self):
        self.tmp.cleanup()

    def path(self, *p):
        return os.path.join(self.root, *p)

    def test_compare_counts_equal_files_and_names_every_difference(self):
        write(self.root, {"want/a.csv": "1", "want/b.csv": "2", "got/a.csv": "1", "got/b.csv": "2"})
        got = tool.files(self.path("got"))[0]
        self.assertEqual(tool.compare("x", self.path("want"), got, tool.grid_normalised), 2)
        write(self.root, {"got/b.csv": "3", "got/c.csv": "4"})
        os.remove(self.path("got", "a.csv"))
        msg = failing(self, tool.compare, "x", self.path("want"), tool.files(self.path("got"))[0], tool.grid_normalised)
        for line in ["missing under Slurm: a.csv", "differs: b.csv", "only under Slurm: c.csv"]:
            self.assertIn(line, msg)

    def test_hidden_temporaries_are_counted_not_compared(self):
        write(self.root, {"d/runs/a.json": "{}", "d/runs/.a.json.9.0.tmp": "{trunc"})
        visible, hidden = tool.files(self.path("d"))
        self.assertEqual(list(visible), [os.path.join("runs", "a.json")])
        self.assertEqual(len(hidden), 1)
        self.assertIn("1 hidden temporaries", tool.hidden_note(hidden))

    def grid(self, name, runs, sweep='{"lr": 1}'):
        files = {f"{name}/grid.toml": "g", f"{name}/sweeps/s.json": sweep}
        files.update({f"{name}/runs/{r}.json": json.dumps({"id": r, "timing": {"s": len(name)}}) for r in runs})
        write(self.root, files)
        return self.path(name)

    def test_a_grid_is_the_union_of_its_shards_and_each_run_is_in_one(self):
        local = self.grid("local", ["r1", "r2", "r3"])
        write(self.root, {"local-report/tables.md": "t", "slurm-report/tables.md": "t"})
        shards = [self.grid("s1", ["r1"]), self.grid("s2", ["r2", "r3"])]
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            tool.compare_grid(local, self.path("local-report"), shards, self.path("slurm-report"))
        self.assertIn("5 result files and 1 report files equal", out.getvalue())
        twice = [self.grid("s1", ["r1", "r2"]), self.grid("s2", ["r2", "r3"])]
        self.assertIn("is in two shards", failing(self, tool.compare_grid, local, self.path("local-report"), twice, self.path("slurm-report")))
        bad_sweep = [self.grid("s1", ["r1"]), self.grid("s2", ["r2", "r3"], sweep='{"lr": 2}')]
        msg = failing(self, tool.compare_grid, local, self.path("local-report"), bad_sweep, self.path("slurm-report"))
        self.assertIn("differs: " + os.path.join("sweeps", "s.json"), msg)

    def test_a_study_compares_its_flights_byte_for_byte_and_its_pinn_records_without_timing(self):
        write(self.root, {
            "local/flights/f.json": '{"mae": 1}',
            "local/pinns/adam.json": '{"row": 1, "timing": {"train_s": 2}}',
            "local/invocation-1.json": "a",
            "slurm/flights/f.json": '{"mae": 1}',
            "slurm/pinns/adam.json": '{"row": 1, "timing": {"train_s": 5}}',
            "slurm/invocation-2.json": "b",
        })
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            tool.compare_study(self.path("local"), self.path("slurm"))
        self.assertIn("2 files equal", out.getvalue())
        write(self.root, {"slurm/flights/f.json": '{"mae": 1.0}'})  # same JSON value, other bytes
        self.assertIn("differs: " + os.path.join("flights", "f.json"), failing(self, tool.compare_study, self.path("local"), self.path("slurm")))


if __name__ == "__main__":
    unittest.main()
