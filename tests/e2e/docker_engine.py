"""A Docker daemon of the tests' own, the base image it builds on, and the project's image built on it.

The daemon runs as the machine's root with every path in a temporary directory (data, exec state, its
socket), no bridge and no iptables rules of its own, so that it touches nothing of the machine's and
leaves nothing behind; every container runs with host networking, so all traffic stays on loopback.

The base image is ``python:3.11-slim`` where a registry answers. Where none does (these machines), it is
made from Debian's own packages: ``debootstrap --variant=minbase`` of bookworm with Python and its venv
module, plus the machine's extra certificate authorities (a TLS-inspecting proxy's: the image's pip
must trust what the host's pip trusts). That tarball is kept in the user's cache directory
(``$XDG_CACHE_HOME/bicopter-sitl/docker-base/``), named by a digest of its recipe and of those
certificates, and made again only when it is missing or either changes.

``.ci/run`` prepares all this in the background while it installs the test environment
(``python3 tests/e2e/docker_engine.py prepare DIR``, standard library only) and passes ``DIR`` to the suite
as ``$BICOPTER_DOCKER_STATE``; the tests then fly the image on that daemon (:func:`prepared_engine`) and
the preparing process, stopped by ``.ci/run`` at its end, stops the daemon and removes what it wrote.
Without that variable the tests start and build everything themselves.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import signal
import subprocess
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
REGISTRY_BASE = "python:3.11-slim"
SUITE = "bookworm"
MIRROR = "http://deb.debian.org/debian"
PACKAGES = ("python3", "python3-venv", "ca-certificates")
CA_DIR = Path("/usr/local/share/ca-certificates")
PRUNED = ("var/cache/apt", "var/lib/apt/lists", "usr/share/doc", "usr/share/man", "usr/share/locale", "usr/share/info")
RECIPE = f"debootstrap --variant=minbase --include={','.join(PACKAGES)} {SUITE} {MIRROR}; pruned {' '.join(PRUNED)}"
IMAGE = "bicopter-sitl:latest"
"""The name the compose files run; the tests build it from the work tree."""


class DockerUnavailableError(Exception):
    """Why no daemon can be started here (the tests skip with it)."""


def cache_dir() -> Path:
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "bicopter-sitl" / "docker-base"


def _tool(name: str) -> str:
    path = shutil.which(name) or next((p for p in (f"/usr/sbin/{name}", f"/usr/bin/{name}") if Path(p).exists()),
                                      None)
    if path is None:
        raise DockerUnavailableError(f"{name} is not installed (apt-get install docker.io docker-compose debootstrap)")
    return path


class DockerEngine:
    """``dockerd`` in a temporary directory; :meth:`run` calls the docker CLI against it."""

    def __init__(self, attach: str | None = None) -> None:
        """Start a daemon of our own, or (``attach``: a ``unix://`` socket) use one another process owns."""
        self.owned = attach is None
        if attach is not None:
            self.docker = _tool("docker")
            self.root = None
            self.env = {**os.environ, "DOCKER_HOST": attach, "DOCKER_BUILDKIT": "0", "COMPOSE_DOCKER_CLI_BUILD": "0"}
            return
        if os.geteuid() != 0:
            raise DockerUnavailableError("dockerd needs root, and the tests do not run as root")
        self.dockerd, self.docker = _tool("dockerd"), _tool("docker")
        self.root = Path(tempfile.mkdtemp(prefix="bicopter-docker-", dir="/tmp"))  # short: socket paths < 108
        self.env = {**os.environ, "DOCKER_HOST": f"unix://{self.root}/docker.sock", "DOCKER_BUILDKIT": "0",
                    "COMPOSE_DOCKER_CLI_BUILD": "0"}
        self.log = (self.root / "dockerd.log").open("wb")
        self.process = subprocess.Popen(
            [self.dockerd, "--bridge=none", "--iptables=false", "--ip6tables=false",
             f"--data-root={self.root}/data", f"--exec-root={self.root}/exec", f"--pidfile={self.root}/dockerd.pid",
             f"-H=unix://{self.root}/docker.sock"], stdout=self.log, stderr=subprocess.STDOUT,
            start_new_session=True)
        deadline = time.monotonic() + 60
        while self.run("version", check=False, timeout=10).returncode != 0:
            if self.process.poll() is not None or time.monotonic() > deadline:
                tail = (self.root / "dockerd.log").read_text(errors="replace")[-2000:]
                self.stop()
                raise DockerUnavailableError(f"dockerd did not start: {tail}")
            time.sleep(0.3)

    def run(self, *args: str, check: bool = True, timeout: float = 120, **kwargs) -> subprocess.CompletedProcess:
        result = subprocess.run([self.docker, *args], env=self.env, capture_output=True, text=True, timeout=timeout,
                                **kwargs)
        if check and result.returncode != 0:
            raise AssertionError(f"docker {' '.join(args)}: rc {result.returncode}\n{result.stdout}\n{result.stderr}")
        return result

    def compose(self, *args: str, check: bool = True, timeout: float = 180) -> subprocess.CompletedProcess:
        """``docker-compose`` (Compose v1, Debian's) or the ``docker compose`` plugin, against this daemon."""
        v1 = shutil.which("docker-compose")
        command = [v1] if v1 else [self.docker, "compose"]
        result = subprocess.run([*command, *args], env=self.env, capture_output=True, text=True, timeout=timeout)
        if check and result.returncode != 0:
            raise AssertionError(f"compose {' '.join(args)}: rc {result.returncode}\n{result.stdout}\n{result.stderr}")
        return result

    def stop(self) -> None:
        """Stop the daemon (its containers with it) and remove everything it wrote; nothing for one attached."""
        if not self.owned:
            return
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(self.process.pid, signal.SIGKILL)
                self.process.wait()
        self.log.close()
        with contextlib.suppress(OSError):  # overlay mounts a killed daemon left
            mounts = [line.split()[1] for line in Path("/proc/mounts").read_text().splitlines()
                      if line.split()[1].startswith(str(self.root))]
            for mount in sorted(mounts, key=len, reverse=True):
                subprocess.run(["umount", "-l", mount], capture_output=True, check=False)
        shutil.rmtree(self.root, ignore_errors=True)


def recipe_digest() -> str:
    digest = hashlib.sha256(RECIPE.encode())
    for cert in sorted(CA_DIR.glob("*.crt")) if CA_DIR.is_dir() else []:
        digest.update(cert.name.encode() + cert.read_bytes())
    return digest.hexdigest()[:16]


def debian_base_tarball(say=print) -> Path:
    """The cached root file system of the Debian base, made now if missing (about a minute and 70 MB)."""
    tarball = cache_dir() / f"{SUITE}-python3-{recipe_digest()}.tar"
    if tarball.is_file():
        return tarball
    debootstrap = _tool("debootstrap")
    tarball.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="bicopter-base-", dir=tarball.parent) as work:
        root = Path(work) / "root"
        say(f"building the Debian base image ({RECIPE}) into {tarball}")
        result = subprocess.run([debootstrap, "--variant=minbase", f"--include={','.join(PACKAGES)}", SUITE,
                                 str(root), MIRROR], capture_output=True, text=True, timeout=900)
        if result.returncode != 0:
            raise DockerUnavailableError(f"debootstrap failed: {result.stdout[-1500:]}{result.stderr[-1500:]}")
        if CA_DIR.is_dir() and any(CA_DIR.glob("*.crt")):
            for cert in CA_DIR.glob("*.crt"):
                shutil.copy(cert, root / "usr/local/share/ca-certificates" / cert.name)
            subprocess.run(["chroot", str(root), "update-ca-certificates"], check=True, capture_output=True)
        for pruned in PRUNED:
            for entry in (root / pruned).glob("*"):
                shutil.rmtree(entry) if entry.is_dir() and not entry.is_symlink() else entry.unlink()
        partial = tarball.with_suffix(".tar.tmp")
        subprocess.run(["tar", "-C", str(root), "-cf", str(partial), "."], check=True)
        partial.rename(tarball)
    return tarball


def base_image(engine: DockerEngine, say=print) -> str:
    """``python:3.11-slim`` if a registry gives it, else the Debian base imported from the cache."""
    if engine.run("pull", REGISTRY_BASE, check=False, timeout=120).returncode == 0:
        return REGISTRY_BASE
    tarball = debian_base_tarball(say)
    name = f"bicopter-base:{tarball.stem}"
    engine.run("import", str(tarball), name, timeout=300)
    return name


def build_image(engine: DockerEngine, base: str, tag: str = IMAGE) -> float:
    """Build ``docker/Dockerfile`` from the work tree as a user does, on ``base``; the wall seconds it took.
    Host networking for the build's pip (the daemon has no bridge)."""
    start = time.monotonic()
    engine.run("build", "--network", "host", "--build-arg", f"BASE={base}", "-f", "docker/Dockerfile", "-t", tag,
               ".", cwd=REPO, timeout=1200)
    return time.monotonic() - start


def prepared_engine(state_dir: Path, timeout_s: float = 1800.0, say=print) -> tuple[DockerEngine, dict]:
    """The daemon and image ``prepare`` made in ``state_dir``, waiting for them to be ready.

    Raises :class:`DockerUnavailableError` with the preparing process's reason when it could not.
    """
    deadline = time.monotonic() + timeout_s
    said = False
    while time.monotonic() < deadline:
        if (state_dir / "unavailable").exists():
            raise DockerUnavailableError((state_dir / "unavailable").read_text())
        if (state_dir / "failed").exists():
            raise AssertionError(f"preparing the image failed: {(state_dir / 'failed').read_text()[-3000:]}")
        if (state_dir / "state.json").exists():
            state = json.loads((state_dir / "state.json").read_text())
            return DockerEngine(attach=state["docker_host"]), state
        if not said:
            say(f"waiting for the image being prepared in {state_dir}")
            said = True
        time.sleep(1.0)
    raise AssertionError(f"the image prepared in {state_dir} was not ready within {timeout_s:g} s")


class _Stopped(BaseException):
    """SIGTERM or SIGINT: whatever runs (a build) is abandoned, its child killed, the daemon stopped."""


def _stop(*_args):
    raise _Stopped


def prepare(state_dir: Path) -> int:
    """Start a daemon, make the base, build the image, write ``state.json``; on SIGTERM stop and clean up."""
    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    engine = None
    try:
        try:
            engine = DockerEngine()
        except DockerUnavailableError as exc:
            (state_dir / "unavailable").write_text(str(exc))
            signal.pause()
        try:
            start = time.monotonic()
            base = base_image(engine)
            build_s = build_image(engine, base)
            size_mb = int(engine.run("image", "inspect", IMAGE, "--format", "{{.Size}}").stdout) / 1e6
            state = {"docker_host": engine.env["DOCKER_HOST"], "base": base, "build_s": build_s, "size_mb": size_mb,
                     "prepare_s": time.monotonic() - start}
            partial = state_dir / "state.json.tmp"
            partial.write_text(json.dumps(state))
            partial.rename(state_dir / "state.json")
            print(f"prepared {IMAGE} on {base}: {state['prepare_s']:.0f} s, the build {build_s:.0f} s, "
                  f"{size_mb:.0f} MB", flush=True)
        except Exception as exc:  # noqa: BLE001 - said in the state folder, where the tests read it
            (state_dir / "failed").write_text(f"{type(exc).__name__}: {exc}")
        while True:
            signal.pause()
    except _Stopped:
        pass
    finally:
        if engine is not None:
            engine.stop()
    return 0


if __name__ == "__main__":
    import sys

    if len(sys.argv) != 3 or sys.argv[1] != "prepare":
        sys.exit("usage: python3 tests/e2e/docker_engine.py prepare STATE_DIR")
    sys.exit(prepare(Path(sys.argv[2])))
