"""tugsim's errors: TugsimError (it cannot start as asked) and _Bad (a control request it refuses, 400)."""


class TugsimError(Exception):
    pass


class _Bad(Exception):
    pass
