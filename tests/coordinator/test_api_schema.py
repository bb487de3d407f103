"""Schemathesis against the coordinator's own OpenAPI document, served for real.

Every operation is called with generated inputs (valid and invalid); no call may give
a server error, and every response must match what the OpenAPI document declares.
(schemathesis's pytest plugin does not load under pytest 9, so the operations are
driven with Hypothesis directly.)
"""

from __future__ import annotations

import schemathesis
from cluster import Cluster, small_job
from hypothesis import HealthCheck, given, settings
from schemathesis.config import (
    GenerationConfig,
    ProjectConfig,
    ProjectsConfig,
    SchemathesisConfig,
)
from schemathesis.specs.openapi.checks import positive_data_acceptance


def test_api_conforms_to_its_openapi(tmp_path):
    """No generated request to any endpoint gives a 5xx, and every response matches the
    status codes, content types and schemas the OpenAPI document declares."""
    c = Cluster(tmp_path, extra=["--max-queued-jobs", "10000"])
    try:
        c.start_coordinator()
        c.submit(small_job())
        # any text, lone surrogates and NUL included (the default keeps to UTF-8); the
        # non-finite numbers are test_inputs' (JSON Schema cannot ask for them)
        config = SchemathesisConfig(
            projects=ProjectsConfig(
                default=ProjectConfig(generation=GenerationConfig(codec=None, allow_x00=True))
            )
        )
        schema = schemathesis.openapi.from_url(f"{c.url}/openapi.json", config=config)
        checked = []
        for result in schema.get_all_operations():
            op = result.ok()
            if op.path.endswith("/events"):
                continue  # an endless stream; covered by the SSE tests

            @given(case=op.as_strategy())
            @settings(
                max_examples=40,
                deadline=None,
                database=None,
                suppress_health_check=list(HealthCheck),
            )
            def check(case):
                # cross-field rules (step_length < 2 * radius, crossover + mutation <= 1,
                # elitism < population...) cannot be written in JSON Schema, so a
                # schema-valid body may rightly get 422: that one check is left out
                case.call_and_validate(
                    headers=c.headers(), excluded_checks=[positive_data_acceptance]
                )

            check()
            checked.append(f"{op.method.upper()} {op.path}")
        assert len(checked) >= 11, checked
    finally:
        c.close()
