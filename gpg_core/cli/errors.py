"""One clear line, no traceback, for mistakes a user can fix."""
from __future__ import annotations

import functools
import sys

from gpg_core.policy_folder import PolicyError
from gpg_core.scenario import ScenarioError

USER_ERRORS = (ScenarioError, PolicyError, FileNotFoundError, FileExistsError, NotADirectoryError, PermissionError,
               IsADirectoryError)


def reports_user_errors(program: str, *extra_errors: type[Exception]):
    """Decorate a main(): user errors (USER_ERRORS and `extra_errors`) print `program: error: message`
    and exit 2; Ctrl-C exits 130."""
    caught = USER_ERRORS + extra_errors

    def decorate(main):
        @functools.wraps(main)
        def wrapper(argv=None):
            try:
                return main(argv)
            except caught as error:
                print(f"{program}: error: {error}", file=sys.stderr)
                return 2
            except KeyboardInterrupt:
                print(f"{program}: interrupted", file=sys.stderr)
                return 130

        return wrapper

    return decorate
