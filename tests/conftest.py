"""Shared pytest options: --update-golden rewrites the expected outputs of golden tests."""


def pytest_addoption(parser):
    parser.addoption(
        "--update-golden",
        action="store_true",
        default=False,
        help="rewrite tests/golden/**/*.stdout/.stderr/.code from the current CLI, then fail so the diff is reviewed",
    )
