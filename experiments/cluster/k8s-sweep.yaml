# A sharded sweep as a Kubernetes Indexed Job: pod K runs shard K of N of the design
# (JOB_COMPLETION_INDEX gives K; `--shard auto/N` the count) into the shared volume.
# k8s-submit.sh applies it, waits for it to complete and then runs k8s-merge.yaml.
#
# Needs: an image with the ehatune binary on its PATH (build one from the repository with
# `cargo install --path tuner --root /usr/local` in a rust image), and a ReadWriteMany
# PersistentVolumeClaim `ehatune-data` holding the experiments; results go to it too.
# Keep `completions` and SHARDS equal.
apiVersion: batch/v1
kind: Job
metadata:
  name: ehatune-sweep
spec:
  completionMode: Indexed
  completions: 64
  parallelism: 16
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: ehatune:latest
          env:
            - name: EXPERIMENT
              value: /data/experiments/sweep.toml
            - name: RESULTS
              value: /data/results/sweep-64
            - name: SHARDS
              value: "64"
          command: ["/bin/sh", "-c", "mkdir -p \"$RESULTS/shards\" && shard=\"$RESULTS/shards/shard-$JOB_COMPLETION_INDEX\" && if [ -f \"$shard/manifest.json\" ]; then exec ehatune sweep --resume \"$shard\" --threads 4 --quiet; else exec ehatune sweep \"$EXPERIMENT\" --shard auto/$SHARDS --threads 4 --quiet --out \"$shard\"; fi"]
          resources:
            requests:
              cpu: "4"
              memory: 2Gi
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: ehatune-data
