"""One declaration per setting (issue 28): the CLI's settings flags are made from the
models' Fields, so a field added to a model is a flag, with the Field's help, bounds and
default, and its value reaches the job spec, with no edit to the CLI; and job-id
compatibility for a field added later is one rule, named by its model."""

from __future__ import annotations

import argparse

import pytest
from pydantic import Field

from islandgp.cli.model_flags import flag_fields, section_flags, spec_sections
from islandgp.cli.options import resolve_env, scope_env
from islandgp.common.settings import GPSettings, LearningSettings, MigrationSettings
from islandgp.common.world.world_settings import WorldSettings


class ScratchGP(GPSettings):
    """GPSettings with one setting more, as a contributor would add it."""

    brood_size: int = Field(3, ge=1, le=9, description="children bred per crossover")
    cooling: float = Field(0.5, gt=0, le=1, description="how fast the temperature falls")
    shuffle: bool = Field(False, description="shuffle the parents first")
    offset: int = Field(0, description="an unbounded whole number")


def parser_of(model):
    """An `islandgp scratch` command whose flags are the model's; (parse, help text,
    {dest: field})."""
    root = argparse.ArgumentParser(prog="islandgp")
    sub = root.add_subparsers(dest="command")
    p = sub.add_parser("scratch")
    fields = section_flags(p, model)
    scope_env(root)

    def parse(argv: list[str]) -> argparse.Namespace:
        args = root.parse_args(["scratch", *argv])
        resolve_env(root, args)
        return args

    return parse, p.format_help(), fields


def test_a_new_gp_setting_is_a_flag_from_its_one_declaration(monkeypatch):
    parse, text, fields = parser_of(ScratchGP)
    text = " ".join(text.split())
    assert "--brood-size" in text and "children bred per crossover (default 3)" in text
    assert "how fast the temperature falls (default 0.5)" in text
    args = parse(["--brood-size", "5", "--cooling", "0.25", "--shuffle", "yes", "--offset", "-3"])
    assert spec_sections(args, {"gp": fields})["gp"] == {
        "brood_size": 5,
        "cooling": 0.25,
        "shuffle": True,
        "offset": -3,
    }
    # its bounds are the Field's: 1..9, and above 0 for the float
    for bad in (["--brood-size", "10"], ["--brood-size", "0"], ["--cooling", "0"]):
        with pytest.raises(SystemExit):
            parse(bad)
    # and its variable is the command's own, like every other flag's
    monkeypatch.setenv("ISLANDGP_SCRATCH_BROOD_SIZE", "7")
    args = parse([])
    assert spec_sections(args, {"gp": fields}) == {"gp": {"brood_size": 7}}
    # the settings the spec would get take the value
    assert ScratchGP(**spec_sections(args, {"gp": fields})["gp"]).brood_size == 7


def test_a_new_gp_setting_out_of_bounds_names_the_bound(capsys):
    parse, _, _ = parser_of(ScratchGP)
    with pytest.raises(SystemExit):
        parse(["--brood-size", "12"])
    assert "out of range (must be 1..9)" in capsys.readouterr().err


@pytest.mark.parametrize(
    "model, rename",
    [
        (GPSettings, {"selection": "parent_selection"}),
        (LearningSettings, {}),
        (MigrationSettings, {"count": "emigrants", "mode": "migration_mode"}),
        (WorldSettings, {}),
    ],
)
def test_every_setting_of_evolve_shows_its_models_default(model, rename):
    """`islandgp evolve --help` has a flag for every field of the GP, learning and
    migration settings and every scalar world setting, and each help shows the model's
    own default (before, `--migration-mode` said "default async" while the model's was
    sync, and `sync_timeout` had no flag)."""
    from test_cli_hygiene import help_of

    text = " ".join(help_of("evolve").split())
    skip = {"robot"}  # a nested model: in --world FILE
    for name in model.model_fields:
        if name in skip:
            continue
        assert "--" + rename.get(name, name).replace("_", "-") in text, name
    fields = flag_fields(model, rename)
    for dest, name in fields.items():
        info = model.model_fields[name]
        if info.default not in (None, ()) and not isinstance(info.default, tuple):
            flag = "--" + dest.replace("_", "-")
            after = text[text.index(flag + " ", text.index("options:")) :]
            assert f"(default {info.default})" in after[:400], (flag, after[:400])


def test_a_setting_added_later_keeps_the_ids_of_specs_without_it():
    """The one rule of identity: a field named in its model's `HASHED_WHEN_SET` is left
    out of job ids, score hashes and checkpoints while it holds its default, so adding
    it changes no id written before; set, it is hashed like any other."""
    from islandgp.common.frozen_model import identity_document
    from islandgp.common.settings import settings_document

    class Later(ScratchGP):
        HASHED_WHEN_SET = {
            **GPSettings.HASHED_WHEN_SET,
            "brood_size": None,
            "cooling": "brood_size",  # changes nothing while brood_size is at its default
            "shuffle": None,
            "offset": None,
        }

    before = GPSettings().identity()
    assert Later().identity() == before
    # a field the model does not name is hashed, at its default too
    assert ScratchGP().identity()["brood_size"] == 3
    assert Later(brood_size=4).identity() == {**before, "brood_size": 4}
    # a field that serves another changes nothing, and is left out, while that one is off
    assert Later(cooling=0.9).identity() == before
    assert Later(brood_size=4, cooling=0.9).identity() == {
        **before,
        "brood_size": 4,
        "cooling": 0.9,
    }
    # an older document (without the field) and a new one at its default compare equal
    assert identity_document(Later, {**before, "brood_size": 3}) == before
    # the settings' own later fields: a default robot, one trial, no point mutation, no
    # initial programs are left out of a checkpoint's settings as of old
    doc = settings_document({"gp": GPSettings().model_dump(mode="json"), "world": {"trials": 1}})
    assert doc == {"gp": before, "world": {}}
