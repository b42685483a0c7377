# A roboloop sweep as a Kubernetes Indexed Job: 8 completions, each pod runs the shard
# given by its JOB_COMPLETION_INDEX and writes to its own folder on a shared volume.
# Apply with:    kubectl apply -f docs/k8s_indexed_job.yaml
# Then merge:    roboloop merge /results/shard-* --out /results/all
apiVersion: batch/v1
kind: Job
metadata:
  name: roboloop-sweep
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimit: 16          # a pod that fails is retried; it resumes from its runs.jsonl
  template:
    spec:
      restartPolicy: OnFailure
      containers:
        - name: roboloop
          image: registry.example/roboloop:latest   # an image with the roboloop binary
          command: ["/bin/sh", "-c"]
          args:
            - >-
              roboloop batch scenes/mr_scenario2.ron
              --seeds 0..400
              --set 'robots[0].sensors.camera.tilt_down_deg=20,30,40'
              --jobs 4
              --shard "${JOB_COMPLETION_INDEX}/8"
              --out "/results/shard-${JOB_COMPLETION_INDEX}"
          resources:
            requests: { cpu: "4", memory: "2Gi" }
          volumeMounts:
            - { name: results, mountPath: /results }
      volumes:
        - name: results
          persistentVolumeClaim: { claimName: roboloop-results }
