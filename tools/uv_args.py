"""Print the uv options that give `uv pip install` the indexes, links and constraints pip is
configured with (uv reads no pip.conf): `make` installs with uv, else with pip."""
import shlex
import subprocess
import sys

OPTIONS = {"index-url": "--index-url", "extra-index-url": "--extra-index-url",
           "find-links": "--find-links", "constraint": "--constraint"}


def main() -> None:
    listing = subprocess.run([sys.executable, "-m", "pip", "config", "list"],
                             capture_output=True, text=True).stdout
    args: list[str] = []
    for line in listing.splitlines():
        key, _, value = line.partition("=")
        flag = OPTIONS.get(key.rsplit(".", 1)[-1])
        for item in shlex.split(value)[0].split() if flag and value else ():
            if [flag, item] != args[-2:] and item not in args:
                args += [flag, item]
    if "--extra-index-url" in args or "--find-links" in args:
        args += ["--index-strategy", "unsafe-best-match"]  # pip's view: every index at once
    print(shlex.join(args))


if __name__ == "__main__":
    main()
