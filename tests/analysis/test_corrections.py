"""The corrections table: every entry is a switch of the core, on in the committed file."""


def test_every_correction_of_the_table_is_a_core_switch_and_its_off_value_differs():
    from dataclasses import fields

    from research.analysis.corrections import OFF
    from research.control.core import CoreParams, load_params

    names = {f.name for f in fields(CoreParams)}
    committed = load_params()
    for name, off in OFF.items():
        assert name in names, name
        assert getattr(committed, name) != off, f"{name} is already off in the committed file"
