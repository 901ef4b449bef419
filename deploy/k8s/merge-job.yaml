# Joins /data/shards/* into /data/dataset once cloth-gpu-generate has completed; merge checks
# every file against its shard's manifest and refuses a missing or foreign shard.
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
          command:
            - /bin/sh
            - -c
            - exec cloth-gpu merge --out /data/dataset /data/shards/*
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: cloth-gpu-data
