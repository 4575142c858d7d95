# The merge step of k8s-sweep.yaml: joins the shard folders into one run folder (then its
# firmware export and report). Apply it once the Indexed Job has completed (k8s-submit.sh
# waits for that).
apiVersion: batch/v1
kind: Job
metadata:
  name: ehatune-merge
spec:
  backoffLimit: 1
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: ehatune:latest
          env:
            - name: RESULTS
              value: /data/results/sweep-64
          command: ["/bin/sh", "-c", "exec ehatune merge \"$RESULTS\"/shards/shard-* --out \"$RESULTS/run\" --threads 4 --quiet"]
          resources:
            requests:
              cpu: "4"
              memory: 4Gi
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: ehatune-data
