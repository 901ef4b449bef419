# One shard of a cloth-gpu dataset per completion index, written to a shared volume at
# /data/shards/K. `completions` is the number of shards; set SHARDS to the same number.
#   kubectl apply -f deploy/k8s/generate-job.yaml   then, when it has completed,
#   kubectl apply -f deploy/k8s/merge-job.yaml
# A failed index is retried by the Job (backoffLimitPerIndex) and completes its shard to the
# same bytes. The image is one you build with cloth-gpu on its PATH; the claim is yours.
apiVersion: batch/v1
kind: Job
metadata:
  name: cloth-gpu-generate
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: generate
          image: cloth-gpu:latest
          env:
            - name: SHARDS
              value: "4"
            - name: INSTANCES
              value: "24"
            - name: SEED
              value: "3"
          command:
            - /bin/sh
            - -c
            - >-
              exec cloth-gpu generate --instances "$INSTANCES" --seed "$SEED"
              --shard env --shard-count "$SHARDS" --out "/data/shards/$JOB_COMPLETION_INDEX" ${GENERATE_ARGS:-}
          resources:
            requests:
              cpu: "2"
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: cloth-gpu-data
