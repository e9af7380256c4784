"""Shared fixtures: the repository root and the CLI binary (built by ci/test's
`cargo test --workspace --release`, or `cargo build --release`)."""

import os
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


def cli_path() -> pathlib.Path:
    if os.environ.get("QUADPINN_CLI"):
        return pathlib.Path(os.environ["QUADPINN_CLI"])
    target = pathlib.Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    if not target.is_absolute():
        target = ROOT / target
    return target / "release" / "quadpinn"


@pytest.fixture(scope="session")
def root() -> pathlib.Path:
    return ROOT


@pytest.fixture(scope="session")
def cli() -> pathlib.Path:
    path = cli_path()
    if not path.exists():
        if os.environ.get("QUADPINN_REQUIRE_CLI") == "1":
            pytest.fail(f"the CLI binary {path} is missing (cargo build --release builds it)")
        pytest.skip(f"the CLI binary {path} is missing (cargo build --release builds it)")
    return path
