# The image the KubeRay manifest runs: Ray plus this viewil checkout and its plugins.
#   docker build -f cluster/Dockerfile -t <registry>/viewil:0.1.0 .
FROM rayproject/ray:2.61.0-py311-cpu
WORKDIR /home/ray/viewil
COPY --chown=ray:users pyproject.toml README.md ./
COPY --chown=ray:users view_core ./view_core
COPY --chown=ray:users plugins ./plugins
RUN pip install --no-cache-dir torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu \
    && pip install --no-cache-dir -e .
ENV OMP_NUM_THREADS=1
