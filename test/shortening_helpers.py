"""What the way shorteners were built from, recorded for a test."""

from hrl_agent.learn import trainer as trainer_module


def record_stored_models(monkeypatch, near_cells=False) -> list:
    """Patch ``StoredModel``; each one built appends (own rows, every task's rows or None).

    With ``near_cells`` each entry also ends with the model's ``near_cells``.
    """
    seen = []

    class Recorded(trainer_module.StoredModel):
        def __init__(self, rows, world_rows=None, **options):
            super().__init__(rows, world_rows, **options)
            seen.append((len(rows['action']),
                         None if world_rows is None else len(world_rows['action'])) +
                        ((self.near_cells,) if near_cells else ()))
    monkeypatch.setattr(trainer_module, 'StoredModel', Recorded)
    return seen
