"""What proves the accuracy: the swath separation between passes, the verdict, the QA of strips without a trajectory."""
