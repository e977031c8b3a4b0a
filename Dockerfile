# CPU image of sagin: installs the package as CI does (the CPU build of torch, pinned by
# constraints-cpu.txt) and runs the tests by default.
#
#   docker build -t sagin .
#   docker run --rm sagin                                   # make test (ruff, mypy, pytest)
#   docker run --rm -v "$PWD/logs:/sagin/logs" sagin .venv/bin/python train.py --profile quick
FROM python:3.11-slim

ENV PIP_DISABLE_PIP_VERSION_CHECK=1 \
    OPENBLAS_NUM_THREADS=1 \
    MPLBACKEND=Agg
RUN apt-get update \
    && apt-get install -y --no-install-recommends make git \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /sagin
# Dependencies first (a layer that survives code changes), then the code.
COPY pyproject.toml setup.cfg constraints-cpu.txt Makefile README.md ./
COPY sagin/__init__.py sagin/__init__.py
COPY policies/__init__.py policies/__init__.py
RUN touch train.py && make install
COPY . .
RUN .venv/bin/pip install --no-deps -e . -c constraints-cpu.txt
CMD ["make", "test"]
