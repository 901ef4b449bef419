# Joins /data/shards/* into /data/dataset once cloth-gpu-generate has completed; merge checks
# every file against its shard's manifest and refuses a missing or foreign shard. FORMAT
# webdataset packs the samples into tar shards (/data/dataset/shards/*.tar).
apiVersion: batch/v1
kind: Job
metadata:
  name: cloth-gpu-merge
spec:
  backoffLimit: 1
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: cloth-gpu:latest
          env:
            - name: FORMAT
              value: folder
          command:
            - /bin/sh
            - -c
            - exec cloth-gpu merge --format "${FORMAT:-folder}" --out /data/dataset /data/shards/*
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: cloth-gpu-data
