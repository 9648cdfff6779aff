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
"""

from __future__ import annotations

import contextlib
import hashlib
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

    def __init__(self) -> None:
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
        """Stop the daemon (its containers with it) and remove everything it wrote."""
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
